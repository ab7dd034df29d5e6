"""Where the shipped data live (``configs/``, package data ``aer_robot.configs``) and how a
file given by name is found among them (thesis 7.1, 7.3: the inputs a scene names).

A leaf module: scene loading and the properties that read files at binding time (posture
files, shape sets) both use it, so neither imports the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean


def configs_dir() -> Path:
    """The shipped data directory (``configs/`` of the source tree, installed as package
    data ``aer_robot.configs``)."""
    return Path(str(resources.files("aer_robot.configs")))


def find_named(kind: str, name_or_path: str, suffixes: Sequence[str],
               extra_dirs: Sequence[Path] = ()) -> Path:
    """A file given by path, or by name in extra_dirs then configs/<kind>."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    dirs = [*extra_dirs, configs_dir() / kind]
    for d in dirs:
        for suf in ("", *suffixes):
            cand = d / f"{name_or_path}{suf}"
            if cand.is_file():
                return cand
    known = sorted({f.stem for d in dirs if d.is_dir() for f in d.iterdir()
                    if f.suffix in suffixes})
    raise InputError(SourceLocation(name_or_path), f"no {singular(kind)} {name_or_path!r}",
                     f"a path or one of {known}", suggestion=did_you_mean(name_or_path, known))


#: the singular of each kind of shipped file (``configs/<kind>``), for messages
_SINGULAR: Final = {"sketches": "sketch", "edits": "edits file", "scenes": "scene",
                    "postures": "posture file", "shapesets": "shape set",
                    "actions": "action file", "properties": "properties file",
                    "robots": "robot"}


def singular(kind: str) -> str:
    """``sketches`` -> ``sketch``: the word for one file of a kind, in messages."""
    return _SINGULAR.get(kind, kind.removesuffix("s"))


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def find_shared(kind: str, name: str, suffixes: Sequence[str], here: Path,
                loc: SourceLocation, *, folders: bool = False) -> Path:
    """A file a shared file (a scene, sketch, edits or action file) loads: ``name``
    resolves only inside ``here`` (the referring file's own folder, subfolders included)
    or the shipped configs (by name in ``configs/<kind>``), after following symbolic
    links. An absolute path, or one that leads out of those folders, is refused before
    anything is read, so an error never shows a line of a file outside them (issue 17,
    point 8). ``folders``: a folder is a match too (a scene's ``actions``)."""
    shipped = configs_dir() / kind
    what = singular(kind)
    article = "an" if what[0] in "aeiou" else "a"
    expected = (f"{article} {what} in the folder of {Path(loc.path).name or 'the file'} or "
                f"the shipped {kind} (a name or a relative path inside them)")
    if Path(name).is_absolute():
        raise InputError(loc, f"{what} {name!r} outside the file's folder", expected)
    for d in (here, shipped):
        for suf in ("", *suffixes):
            cand = d / f"{name}{suf}"
            if not _inside(cand, here) and not _inside(cand, configs_dir()):
                raise InputError(loc, f"{what} {name!r} outside the file's folder", expected)
            if cand.is_file() or (folders and cand.is_dir()):
                return cand
    known = sorted({f.stem for d in (here, shipped) if d.is_dir() for f in d.iterdir()
                    if f.suffix in suffixes})
    raise InputError(loc, f"no {what} {name!r}", expected,
                     suggestion=did_you_mean(name, known))
