"""Composite properties (7.3.3): properties built from other properties, in ``.props`` files.

``<Composite> NAME PARAM...`` ... ``</Composite>`` holds property lines using ``$PARAM``;
using it (``Languid {*} 1.5`` in a sketch) attaches those lines, parameters replaced, to the
same levels with the composite's channel and priority, before merging (7.4.2). Body lines are
checked when the file loads, so a typo is reported at its own line. An example:
docs/core.md, "aer_robot/properties/composite.py".
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.lexer import read_text
from aer_robot.formats.properties import parse_property_lines
from aer_robot.properties.base import (
    Category,
    Channel,
    Level,
    Origin,
    Param,
    Property,
    Registry,
    bind,
)

_OPEN = re.compile(r"^\s*<Composite>\s+(\S+)((?:\s+[A-Za-z_]\w*)*)\s*(#.*)?$", re.IGNORECASE)
_CLOSE = re.compile(r"^\s*</Composite>\s*(#.*)?$", re.IGNORECASE)
_VAR = re.compile(r"\$([A-Za-z_]\w*)")


@dataclass(frozen=True)
class CompositeDef:
    name: str
    params: tuple[str, ...]
    body: tuple[tuple[int, str], ...]  # (line number, text)
    path: str


class CompositeProperty(Property):
    """Base of generated composite classes."""

    category = Category.COMPOSITE
    min_level = Level.ACTION
    combinable = False
    definition: ClassVar[CompositeDef]
    registry: ClassVar[Registry]

    def expand(self, depth: int = 0) -> list[Property]:
        """The low-level properties, bound with this instance's origin (recursively)."""
        if depth > 8:
            raise InputError(self.origin.loc, f"composite {self.name} nested too deeply",
                             "composites that do not (indirectly) contain themselves")
        d = self.definition
        lines = [""] * max((n for n, _ in d.body), default=0)
        for n, text in d.body:
            lines[n - 1] = _VAR.sub(lambda m: str(self.values[m.group(1)]), text)
        out: list[Property] = []
        for call in parse_property_lines("\n".join(lines), d.path):
            o = self.origin
            prop = bind(call, Origin(o.channel, o.channel_name, o.level, o.order,
                                     f"{o.pattern} via {d.name}", call.loc), self.registry)
            if isinstance(prop, CompositeProperty):
                out.extend(prop.expand(depth + 1))
            else:
                out.append(prop)
        return out

    def param_string(self) -> str:
        return " ".join(str(self.values[p]) for p in self.definition.params)


def make_composite(defn: CompositeDef, registry: Registry) -> type[CompositeProperty]:
    attrs: dict[str, Any] = {
        "name": defn.name,
        "params": tuple(Param(p, "word") for p in defn.params),
        "doc": f"Composite from {Path(defn.path).name}: "
        + "; ".join(t.strip() for _, t in defn.body if t.strip()),
        "definition": defn,
        "registry": registry,
    }
    return type(defn.name, (CompositeProperty,), attrs)


def parse_composites(text: str, path: str) -> list[CompositeDef]:
    defs: list[CompositeDef] = []
    current: tuple[str, tuple[str, ...], int] | None = None
    body: list[tuple[int, str]] = []
    for n, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        m = _OPEN.match(raw)
        if m:
            if current is not None:
                raise InputError(SourceLocation(path, n, 1), "<Composite> inside a composite",
                                 f"</Composite> closing {current[0]} (opened at line "
                                 f"{current[2]})")
            if not re.fullmatch(r"[A-Za-z_]\w*", m.group(1)):
                raise InputError(SourceLocation(path, n, raw.find(m.group(1)) + 1),
                                 repr(m.group(1)), "a composite name (letters, digits, _)")
            current = (m.group(1), tuple(m.group(2).split()), n)
            body = []
        elif _CLOSE.match(raw):
            if current is None:
                raise InputError(SourceLocation(path, n, 1), "</Composite> without an open one",
                                 "<Composite> NAME [PARAMS...] first")
            defs.append(CompositeDef(current[0], current[1], tuple(body), path))
            current = None
        elif current is None:
            raise InputError(SourceLocation(path, n, 1), repr(stripped[:30]),
                             "<Composite> NAME [PARAMS...]")
        else:
            body.append((n, raw))
    if current is not None:
        raise InputError(SourceLocation(path, current[2], 1), f"composite {current[0]} not closed",
                         "</Composite>")
    return defs


def load_composites(path: Path, registry: Registry) -> list[type[CompositeProperty]]:
    """Register the composites of a file; every body line must bind (with dummy values)."""
    defs = parse_composites(read_text(path), str(path))
    classes = []
    for d in defs:
        used = {m.group(1) for _, t in d.body for m in _VAR.finditer(t)}
        unknown = used - set(d.params)
        if unknown:
            n, t = next((n, t) for n, t in d.body if any(f"${u}" in t for u in unknown))
            name = sorted(unknown)[0]
            raise InputError(SourceLocation(str(path), n, t.find("$" + name) + 1),
                             f"${name}", f"one of the composite's parameters {d.params}")
        cls = make_composite(d, registry)
        probe = cls(combine=cls.combine_types[0], values={p: "1" for p in d.params},
                    origin=Origin(Channel.SKETCH, "probe", Level.ACTION, 0, "{*}",
                                  SourceLocation(str(path))))
        probe.expand()
        registry.register(cls)
        classes.append(cls)
    return classes


__all__ = ["CompositeDef", "CompositeProperty", "load_composites", "make_composite",
           "parse_composites"]
