"""Properties: the data and functions of every property (7.3.3, Tables 7.9-7.10), the
registry users extend, and the merge rules of 7.4.2.

A property class declares its combination types, category (the MPI operator that applies
it), minimum level, combinability and parameters; an instance carries its values and its
:class:`Origin` (channel, level, order), which the merge sorts by. Numeric parameters merge as
affine maps of the value they act on, so any sequence of ABS, REL, AVG and ADD has one
meaning (a REL with no ABS below scales the element's own value). docs/core.md,
"aer_robot/properties/base.py".
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import TYPE_CHECKING, Any, ClassVar, Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.ast import PropertyCall, Token
from aer_robot.formats.lexer import parse_number as lexer_number

if TYPE_CHECKING:
    from aer_robot.actions import Node
    from aer_robot.mpi import PlanContext


class Channel(IntEnum):
    """Where a property came from, in merge order (7.4.2); shape-solver output merges just
    above nothing so that an action's own explicit values and all sketches and edits
    refine it."""

    SOLVER = 0
    ACTION = 1
    SKETCH = 2
    EDIT = 3
    LIVE = 4


class Level(IntEnum):
    """Action levels (7.3.2)."""

    ACTION = 0
    CYCLE = 1
    POSE = 2
    DOF = 3


class Category(Enum):
    """Which aspect a property affects, hence which MPI operator applies it (7.4, Table 7.9)."""

    GENERATOR = "generator"  # Q: adds actions to the script
    APPLICATOR = "applicator"  # attaches properties to a series of actions
    COMPOSITE = "composite"  # expands into lower-level properties before merging
    SIGNAL = "signal"  # M1
    SHAPE_SOLVER = "shape_solver"  # M2
    SHAPE = "shape"  # M3
    TIMING = "timing"  # M4
    TRANSITION = "transition"  # M5
    POST_BURN_IN = "post_burn_in"  # M6
    REACTIVE = "reactive_controller"
    OTHER = "other"


class Combine(Enum):
    ABS = "ABS"
    REL = "REL"
    AVG = "AVG"
    ADD = "ADD"


COMBINE_WORDS: Final = frozenset(c.value for c in Combine)
# members as constants where every merge reads them: Python 3.11 reads an Enum class's
# attribute through EnumType.__getattr__, some ten times a plain attribute read
_ABS, _REL, _ADD = Combine.ABS, Combine.REL, Combine.ADD


@dataclass(frozen=True)
class Origin:
    """Where and how a property instance was attached (its priority data, Table 7.9)."""

    channel: Channel
    channel_name: str  # e.g. "action:wave.act", "sketch:old_man", "edits:refine.edits"
    level: Level
    order: int  # attachment order within its channel (line order)
    pattern: str  # label pattern or level label it was attached at
    loc: SourceLocation

    def sort_key(self) -> tuple[int, int, int]:
        return (int(self.channel), int(self.level), self.order)

    @property
    def channel_label(self) -> str:
        return self.channel_name


# ---------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------

def parse_number(tok: Token, what: str = "a number") -> float:
    """Numbers as the thesis writes them (the lexer's rules: ``.9``, ``-.3``, ``1.``); a
    ``deg`` suffix converts degrees to radians."""
    if tok.text.endswith("deg") and len(tok.text) > 3:
        return lexer_number(Token(tok.text[:-3], tok.loc), what) * math.pi / 180.0
    return lexer_number(tok, what)


@dataclass(frozen=True)
class Param:
    """One parameter of a property: ``kind`` is number, int, word, bool or choice."""

    name: str
    kind: str = "number"
    choices: tuple[str, ...] = ()
    default: Any = None
    optional: bool = False
    doc: str = ""

    def parse(self, tok: Token) -> Any:
        if self.kind == "number":
            return parse_number(tok, f"a number for {self.name}")
        if self.kind == "int":
            if not re.fullmatch(r"[+-]?\d+", tok.text):
                raise InputError(tok.loc, repr(tok.text), f"an integer for {self.name}")
            return int(tok.text)
        if self.kind == "bool":
            low = tok.text.lower()
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise InputError(tok.loc, repr(tok.text), f"true or false for {self.name}")
            return low in ("true", "1", "yes")
        if self.kind == "tension":
            from aer_robot.skeleton import TENSION_LEVELS

            if tok.text in TENSION_LEVELS:
                return tok.text
            return parse_number(tok, f"a tension for {self.name} (a number or one of "
                                     f"{', '.join(TENSION_LEVELS)})")
        if self.kind == "choice":
            if tok.text not in self.choices:
                raise InputError(tok.loc, repr(tok.text), f"{self.name}: one of {self.choices}",
                                 suggestion=did_you_mean(tok.text, self.choices))
            return tok.text
        return tok.text


# ---------------------------------------------------------------------------------------
# Affine merge of numeric values
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Affine:
    """``x -> scale * x + offset``: the merged effect of ABS/REL/AVG/ADD on one number."""

    scale: float = 1.0
    offset: float = 0.0

    def then(self, combine: Combine, v: float) -> Affine:
        if combine is _ABS:
            return Affine(0.0, v)
        if combine is _REL:
            return Affine(self.scale * v, self.offset * v)
        if combine is _ADD:
            return Affine(self.scale, self.offset + v)
        return Affine(self.scale / 2.0, (self.offset + v) / 2.0)  # AVG

    def __call__(self, x: float) -> float:
        return self.scale * x + self.offset

    @property
    def absolute(self) -> bool:
        return self.scale == 0.0

    def describe(self) -> str:
        if self.absolute:
            return f"= {self.offset:g}"
        parts = []
        if self.scale != 1.0:
            parts.append(f"x {self.scale:g}")
        if self.offset != 0.0:
            parts.append(f"+ {self.offset:g}")
        return " ".join(parts) or "unchanged"


# ---------------------------------------------------------------------------------------
# Property base
# ---------------------------------------------------------------------------------------


@dataclass
class Property:
    """Base of every property (Tables 7.9 and 7.10).

    Subclasses set the class data and implement :meth:`apply`; numeric ones usually need no
    custom :meth:`combine_all`. ``values`` are parsed parameters in ``params`` order.
    """

    name: ClassVar[str] = "Property"
    aliases: ClassVar[tuple[str, ...]] = ()
    category: ClassVar[Category] = Category.OTHER
    min_level: ClassVar[Level] = Level.DOF
    combinable: ClassVar[bool] = True
    combine_types: ClassVar[tuple[Combine, ...]] = (Combine.ABS,)
    default_combine: ClassVar[Combine | None] = None
    params: ClassVar[tuple[Param, ...]] = ()
    #: which parameters merge as affine numbers (the rest: last one wins)
    numeric: ClassVar[tuple[str, ...]] = ()
    doc: ClassVar[str] = ""
    #: attributes of a transition element this property writes (for provenance)
    writes: ClassVar[tuple[str, ...]] = ()

    combine: Combine
    values: dict[str, Any]
    origin: Origin
    #: merged affine maps for numeric params (set by combine_all)
    merged: dict[str, Affine] = field(default_factory=dict)
    #: every instance that went into this merged one (for provenance)
    sources: list[Property] = field(default_factory=list)
    #: memo for derived data (e.g. provenance records) of this immutable-once-merged value
    memo: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        """Parameter values from the tokens after the merge keyword."""
        return parse_params(cls, args, loc)

    # ----- Table 7.10 ----------------------------------------------------------------
    def param_string(self) -> str:
        """GetParamString: the parameters as written."""
        words = [self.combine.value] if len(self.combine_types) > 1 else []
        for p in self.params:
            v = self.values.get(p.name)
            if v is None:
                continue
            words.append(f"{v:g}" if isinstance(v, float) else str(v))
        return " ".join(words)

    @classmethod
    def combine_all(cls, props: Sequence[Property]) -> Property:
        """Combine: merge instances already sorted by priority into one (7.4.2)."""
        first = props[0]
        values = dict(first.values)
        merged: dict[str, Affine] = {}
        for p in props:
            for name in cls.numeric:
                v = p.values.get(name)
                if v is None or isinstance(v, str):  # e.g. a tension level, resolved later
                    continue
                merged[name] = merged.get(name, Affine()).then(p.combine, float(v))
            for k, v in p.values.items():
                if k not in cls.numeric and v is not None:
                    values[k] = v
        out = cls(combine=props[-1].combine, values=values, origin=props[-1].origin,
                  merged=merged, sources=list(props))
        return out

    def apply(self, ctx: PlanContext, node: Node) -> None:
        """Apply: write the (merged) property into the BRep or a solver's data store."""
        raise NotImplementedError(f"{self.name} does not implement apply")

    # ----- helpers for subclasses ----------------------------------------------------
    def effect(self, name: str, base: float) -> float:
        """The merged effect of numeric parameter ``name`` on ``base``."""
        m = self.merged.get(name)
        if m is None:
            v = self.values.get(name)
            return base if v is None else Affine().then(self.combine, float(v))(base)
        return m(base)

    def provenance_params(self) -> str:
        return "; ".join(f"{p.origin.channel_name} {p.origin.pattern}: {p.param_string()}"
                         for p in (self.sources or [self]))


PropertyType = type[Property]


class Registry:
    """Property classes by name (and alias); users register their own and composites."""

    def __init__(self) -> None:
        self._by_name: dict[str, PropertyType] = {}

    def register(self, cls: PropertyType) -> PropertyType:
        for n in (cls.name, *cls.aliases):
            if n in self._by_name and self._by_name[n] is not cls:
                raise ValueError(f"property name {n!r} is already registered")
            self._by_name[n] = cls
        return cls

    def get(self, name: str) -> PropertyType | None:
        return self._by_name.get(name)

    def names(self) -> list[str]:
        return sorted(self._by_name)

    def classes(self) -> list[PropertyType]:
        return sorted(set(self._by_name.values()), key=lambda c: c.name)

    def lookup(self, tok: Token) -> PropertyType:
        cls = self._by_name.get(tok.text)
        if cls is None:
            raise InputError(tok.loc, f"property {tok.text!r}", "a known property name",
                             suggestion=did_you_mean(tok.text, self._by_name))
        return cls

    def copy(self) -> Registry:
        r = Registry()
        r._by_name = dict(self._by_name)
        return r


REGISTRY: Final = Registry()


def register(cls: PropertyType) -> PropertyType:
    """Class decorator adding a property to the default registry."""
    return REGISTRY.register(cls)


#: thesis shorthand inside action descriptions (9.2): ``Time transition 1`` etc.
_SHORTHANDS: Final[dict[tuple[str, str], tuple[str, str]]] = {
    ("Time", "transition"): ("SetDuration", "ABS"),
    ("Time", "hold"): ("SetHoldTime", "ABS"),
}
_SIMPLE_ALIASES: Final[dict[str, tuple[str, str]]] = {
    "2DHermite": ("SetTransitionFunction", "ABS"),
    "DesiredAngle": ("SetDOFValue", "ABS"),
}


def bind(call: PropertyCall, origin: Origin, registry: Registry = REGISTRY) -> Property:
    """Turn a parsed property line into a property instance, checking every parameter.

    Raises InputError at the offending token (unknown property with did-you-mean, bad merge
    keyword, wrong parameter count or type).
    """
    name_tok = call.name
    args = list(call.args)
    shorthand = _SHORTHANDS.get((name_tok.text, args[0].text)) if args else None
    if shorthand:
        name_tok = Token(shorthand[0], name_tok.loc)
        args = [Token(shorthand[1], args[0].loc), *args[1:]]
    elif name_tok.text in _SIMPLE_ALIASES and (not args or args[0].text not in COMBINE_WORDS):
        target, comb = _SIMPLE_ALIASES[name_tok.text]
        name_tok = Token(target, name_tok.loc)
        args = [Token(comb, name_tok.loc), *args]
    elif name_tok.text in _SIMPLE_ALIASES:
        name_tok = Token(_SIMPLE_ALIASES[name_tok.text][0], name_tok.loc)
    cls = registry.lookup(name_tok)
    combine = cls.default_combine or cls.combine_types[0]
    if args and args[0].text in COMBINE_WORDS:
        word = Combine(args[0].text)
        if word not in cls.combine_types:
            raise InputError(args[0].loc, f"merge type {word.value}",
                             f"one of {', '.join(c.value for c in cls.combine_types)} for "
                             f"{cls.name}")
        combine = word
        args = args[1:]
    values = cls.parse_args(args, call.loc)
    return cls(combine=combine, values=values, origin=origin)


def parse_params(cls: PropertyType, args: Sequence[Token], loc: SourceLocation
                 ) -> dict[str, Any]:
    spec = cls.params
    required = [p for p in spec if not p.optional]
    if len(args) < len(required) or len(args) > len(spec):
        want = " ".join(p.name if not p.optional else f"[{p.name}]" for p in spec)
        at = args[len(spec)].loc if len(args) > len(spec) else (args[-1].loc if args else loc)
        raise InputError(at, f"{len(args)} parameters for {cls.name}",
                         f"{cls.name} {want}".strip())
    values: dict[str, Any] = {}
    for p, tok in zip(spec, args, strict=False):
        values[p.name] = p.parse(tok)
    for p in spec[len(args):]:
        values[p.name] = p.default
    return values

