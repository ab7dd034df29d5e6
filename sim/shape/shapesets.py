"""Shape sets (thesis 5.5, 5.7): named, user-extensible regions of posture space.

A shape set is a TOML file in ``configs/shapesets/`` (or any path), adding one needs no code:
its states and parameters are formulas of the intensity ``i`` and of the world point the
character reacts to, evaluated with ``asteval`` in a symbol table of a few names only (never
Python's ``eval``). Every formula is checked when the file loads, so a typo is reported with
the file and key. The file format and the formula names: docs/shape.md, "sim/shape/shapesets.py".
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, Final

import asteval
import numpy as np

from aer_robot.errors import did_you_mean
from aer_robot.sim.errors import SimError
from aer_robot.sim.shape.params import (
    ShapeValues,
    Value,
    anticipation,
    canonical,
    check_value,
    perturb,
)
from aer_robot.sim.shape.spine import COLLAR_STATES, SPINE_CLASSES

TARGET_KINDS: Final = ("reach", "look", "none")
_SAMPLES: Final = ((0.0, 0.0), (0.7, 0.4), (-0.8, -0.6), (1.4, 1.1))


def shapesets_dir() -> Path:
    return Path(str(resources.files("aer_robot.configs"))) / "shapesets"


class ShapeSetError(SimError):
    """A shape-set file that cannot be read or whose formulas do not evaluate."""


def _sgn(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _ramp(x: float, start: float, end: float) -> float:
    if x <= start:
        return 0.0
    return (x - start) / (end - start)


def _smooth(x: float, start: float, end: float) -> float:
    t = min(max((x - start) / (end - start), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


_FUNCTIONS: Final[dict[str, Callable[..., Any]]] = {
    "sqrt": math.sqrt, "abs": abs, "sgn": _sgn, "min": min, "max": max, "clip": _clip,
    "ramp": _ramp, "smooth": _smooth, "degrees": math.degrees, "radians": math.radians,
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "atan2": math.atan2,
}
_CONSTANTS: Final[dict[str, Any]] = {"pi": math.pi, **{c: c for c in SPINE_CLASSES},
                                     **{c: c for c in COLLAR_STATES}}


def _interpreter() -> asteval.Interpreter:
    config = dict(asteval.asteval.MINIMAL_CONFIG)
    config["ifexp"] = True
    interp = asteval.Interpreter(config=config, use_numpy=False, builtins_readonly=True)
    # keep nothing of the default symbol table (it holds open, type, ...): only our names
    for name in list(interp.symtable):
        del interp.symtable[name]
    interp.symtable.update(_FUNCTIONS)
    interp.symtable.update(_CONSTANTS)
    return interp


@dataclass(frozen=True)
class Context:
    """The inputs of a shape set's formulas (module doc)."""

    i: float
    theta: float = 0.0
    height: float = 0.0
    dist: float = 0.0
    has_target: bool = False
    reach: float = 0.0

    def symbols(self) -> dict[str, float]:
        f = math.copysign(math.sqrt(abs(self.theta)), self.theta) if self.theta else 0.0
        return {"i": self.i, "theta": self.theta, "f": f, "height": self.height,
                "dist": self.dist, "reach": self.reach,
                "has_target": 1.0 if self.has_target else 0.0}


@dataclass(frozen=True)
class WorkingRange:
    theta_rad: tuple[float, float] = (-math.pi, math.pi)
    height: tuple[float, float] = (0.0, 2.0)
    distance: tuple[float, float] = (0.0, 10.0)
    reach: tuple[float, float] = (0.0, 10.0)

    def problems(self, ctx: Context) -> list[str]:
        out = []
        for name, value, (lo, hi) in (("angle", ctx.theta, self.theta_rad),
                                       ("height", ctx.height, self.height),
                                       ("distance", ctx.dist, self.distance),
                                       ("shoulder distance", ctx.reach, self.reach)):
            if not lo <= value <= hi:
                out.append(f"{name} {value:.2f} outside [{lo:g}, {hi:g}]")
        return out


@dataclass(eq=False)
class ShapeSet:
    """A loaded shape set: call :meth:`evaluate` for the parameter values at a context."""

    name: str
    path: str
    description: str
    thesis: str
    target: str
    arm: str
    working_range: WorkingRange
    formulas: dict[str, str | float | bool]   # canonical key -> formula or literal
    _compiled: dict[str, Any] = field(default_factory=dict, repr=False)
    _interp: asteval.Interpreter = field(default_factory=_interpreter, repr=False)

    def __post_init__(self) -> None:
        for k, v in self.formulas.items():
            if isinstance(v, str):
                self._interp.error = []
                node = self._interp.parse(v)
                if self._interp.error or node is None:
                    msg = self._interp.error[0].get_error()[1] if self._interp.error else "?"
                    raise ShapeSetError(f"{self.path}: {k} = {v!r} does not parse: {msg}")
                self._compiled[k] = node
        for i, theta in _SAMPLES:  # every formula must evaluate and have the right type
            self.evaluate(Context(i, theta, 0.5, 0.3, True))

    def _eval(self, key: str, symbols: Mapping[str, float]) -> Value:
        lit = self.formulas[key]
        if not isinstance(lit, str):
            return lit
        self._interp.error = []
        self._interp.symtable.update(symbols)
        out = self._interp.run(self._compiled[key], with_raise=False)
        if self._interp.error:
            err = self._interp.error[0].get_error()
            raise ShapeSetError(f"{self.path}: {key} = {lit!r}: {err[0]}: {err[1].strip()}")
        if isinstance(out, (int, float)) and not isinstance(out, bool):
            return float(out)
        if isinstance(out, (str, bool)):
            return out
        raise ShapeSetError(f"{self.path}: {key} = {lit!r} gave {out!r}, not a number, "
                            "state or true/false")

    def evaluate(self, ctx: Context, *, vary: float = 0.0, seed: int = 0,
                 anticipate: float = 0.0) -> ShapeValues:
        """The parameter values (canonical keys) for this context.

        ``vary`` > 0 perturbs the numbers (5.5: the same region, never the same pose twice;
        ``seed`` picks the draw); ``anticipate`` > 0 returns the negated vector scaled by it
        (a wind-up before the move).
        """
        syms = ctx.symbols()
        out: ShapeValues = {}
        for k in self.formulas:
            try:
                out[k] = check_value(k, self._eval(k, syms))
            except SimError as exc:
                if isinstance(exc, ShapeSetError):
                    raise
                raise ShapeSetError(f"{self.path}: {exc}") from None
        if vary > 0:
            out = perturb(out, vary, np.random.default_rng(seed))
        if anticipate > 0:
            out = anticipation(out, anticipate)
        return out


def _pair(table: Mapping[str, Any], key: str, default: tuple[float, float], path: str
          ) -> tuple[float, float]:
    v = table.get(key, default)
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(isinstance(x, (int, float)) for x in v) or not v[0] <= v[1]):
        raise ShapeSetError(f"{path}: [range] {key} = {v!r}: expected [low, high]")
    return float(v[0]), float(v[1])


def parse_shape_set(data: Mapping[str, Any], path: str, name: str) -> ShapeSet:
    known = {"shapeset", "range", "states", "params"}
    extra = set(data) - known
    if extra:
        bad = sorted(extra)[0]
        hint = did_you_mean(bad, known)
        raise ShapeSetError(f"{path}: unknown table [{bad}]"
                            + (f" (did you mean [{hint}]?)" if hint else ""))
    head = data.get("shapeset", {})
    target = head.get("target", "none")
    if target not in TARGET_KINDS:
        raise ShapeSetError(f"{path}: target = {target!r}: expected one of {TARGET_KINDS}")
    arm = head.get("arm", "right")
    if arm not in ("left", "right"):
        raise ShapeSetError(f"{path}: arm = {arm!r}: expected left or right")
    rng = data.get("range", {})
    unknown = set(rng) - {"theta_rad", "height", "distance", "reach"}
    if unknown:
        raise ShapeSetError(f"{path}: unknown [range] key {sorted(unknown)[0]!r}; known: "
                            "theta_rad, height, distance, reach")
    wr = WorkingRange(_pair(rng, "theta_rad", (-math.pi, math.pi), path),
                      _pair(rng, "height", (0.0, 2.0), path),
                      _pair(rng, "distance", (0.0, 10.0), path),
                      _pair(rng, "reach", (0.0, 10.0), path))
    formulas: dict[str, str | float | bool] = {}
    for table in ("states", "params"):
        for k, v in data.get(table, {}).items():
            if not isinstance(v, (str, int, float, bool)):
                raise ShapeSetError(f"{path}: {k} = {v!r}: expected a formula string, a "
                                    "number or true/false")
            try:
                names = canonical(k)
            except SimError as exc:
                raise ShapeSetError(f"{path}: {exc}") from None
            for c in names:
                formulas[c] = float(v) if isinstance(v, int) and not isinstance(v, bool) else v
    return ShapeSet(name=str(head.get("name", name)), path=path,
                    description=str(head.get("description", "")),
                    thesis=str(head.get("thesis", "")), target=target, arm=arm,
                    working_range=wr, formulas=formulas)


def shape_set_names() -> list[str]:
    return sorted(p.stem for p in shapesets_dir().glob("*.toml"))


@cache
def _load(path: str, mtime_ns: int) -> ShapeSet:
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ShapeSetError(f"{path}: unreadable ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ShapeSetError(f"{path}: not valid TOML: {exc}") from None
    return parse_shape_set(data, path, p.stem)


def load_shape_set(name_or_path: str | Path) -> ShapeSet:
    """A shipped shape set by name (``keen_reach``) or a TOML file by path."""
    p = Path(name_or_path)
    if not (p.suffix == ".toml" and p.is_file()):
        p = shapesets_dir() / f"{name_or_path}.toml"
        if not p.is_file():
            names = shape_set_names()
            hint = did_you_mean(str(name_or_path), names)
            raise ShapeSetError(f"no shape set {str(name_or_path)!r}"
                                + (f" (did you mean {hint!r}?)" if hint else "")
                                + f"; shipped: {', '.join(names)}")
    return _load(str(p.resolve()), p.stat().st_mtime_ns)


__all__ = ["Context", "ShapeSet", "ShapeSetError", "WorkingRange", "load_shape_set",
           "parse_shape_set", "shape_set_names", "shapesets_dir"]
