"""Where the shipped data live (``configs/``, package data ``aer_robot.configs``) and how a
file given by name is found among them (thesis 7.1, 7.3: the inputs a scene names).

A leaf module: scene loading and the properties that read files at binding time (posture
files, shape sets) both use it, so neither imports the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path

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
    raise InputError(SourceLocation(name_or_path), f"no {kind[:-1]} {name_or_path!r}",
                     f"a path or one of {known}", suggestion=did_you_mean(name_or_path, known))
