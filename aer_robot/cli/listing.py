"""``aer list``: what ships, by name, without provoking an error (the inputs of thesis 7.1,
7.3: scenes, action files' actions, character sketches, robots, shape sets of 5.5.1).

One name a line; ``--json`` gives a table (name, file, and for actions the file that
defines each).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from aer_robot.cli.common import EXIT_OK, SubParsers

#: what ``aer list`` lists, and the configs/ folder and suffix of each
KINDS: dict[str, tuple[str, str]] = {
    "scenes": ("scenes", ".scene"), "actions": ("actions", ".act"),
    "sketches": ("sketches", ".sketch"), "robots": ("robots", ".toml"),
    "shapesets": ("shapesets", ".toml"),
}


def register(sub: SubParsers) -> None:
    """Add ``list`` to ``aer``."""
    p = sub.add_parser("list", help="list the shipped scenes, actions, sketches, robots or "
                       "shape sets, one name a line",
                       epilog="examples:\n  aer list scenes\n  aer list actions --json")
    p.add_argument("kind", choices=sorted(KINDS), help="what to list")
    p.add_argument("--json", action="store_true",
                   help="a JSON table (name and file of each) instead of names")
    p.set_defaults(func=cmd_list)


def shipped(kind: str) -> list[dict[str, str]]:
    """The shipped entries of ``kind``: name and file, in name order."""
    from aer_robot.shipped import configs_dir

    folder, suffix = KINDS[kind]
    files = sorted((configs_dir() / folder).glob(f"*{suffix}"))
    if kind == "robots":  # NAME.tension.toml are the robots' tension scales
        files = [f for f in files if "." not in f.stem]
    if kind != "actions":
        return [{"name": f.stem, "file": str(f)} for f in files]
    from aer_robot.formats.actions import read_actions

    found: dict[str, Path] = {}
    for f in files:
        for node in read_actions(f):
            found.setdefault(node.name, f)  # the first file that defines it wins, as in a scene
    return [{"name": n, "file": str(f)} for n, f in sorted(found.items())]


def cmd_list(args: argparse.Namespace) -> int:
    rows = shipped(args.kind)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            print(r["name"])
    return EXIT_OK


__all__ = ["KINDS", "cmd_list", "register", "shipped"]
