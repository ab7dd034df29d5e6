"""The body shape solver's low-level parameters and how shape data combine (5.4-5.5.2).

A pose is a set of states (Table 5.3) and a shape vector of numbers, keyed as the thesis's
posture files and shape-set tables write them, with aliases folded together; the vocabulary
lives in :mod:`aer_robot.properties.shape`, and this module adds what the solver does with
the values. Shape data fold in merge order (a later key replaces an earlier one) and the
character's default posture blends in by Table 5.5 (:func:`blend`). Units of every key and
the combining rules: docs/shape.md, "sim/shape/params.py".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

import numpy as np

from aer_robot.properties.shape import (
    SHAPE_ALIASES,
    SHAPE_KEY_BY_NAME,
    SHAPE_KEYS,
    ShapeKey,
    ShapeValue,
    canonical_keys,
    check_shape_value,
)
from aer_robot.sim.errors import SimError
from aer_robot.sim.shape.spine import AMPLITUDES

Value = ShapeValue
ShapeValues = dict[str, Value]
Key = ShapeKey
KEYS: Final = SHAPE_KEYS
BY_NAME: Final = SHAPE_KEY_BY_NAME
ALIASES: Final = SHAPE_ALIASES
COM_KEYS: Final = ("CentreOfMassX", "CentreOfMassZ", "BalanceX", "BalanceZ")


def canonical(name: str) -> tuple[str, ...]:
    """Canonical key name(s) for a written key; raises SimError with a suggestion."""
    try:
        return canonical_keys(name)
    except KeyError as exc:
        raise SimError(f"{exc.args[0]}; known: {', '.join(BY_NAME)}") from None


def check_value(name: str, value: object) -> Value:
    """Type-check one canonical key's value (numbers as float); raises SimError."""
    try:
        return check_shape_value(name, value)
    except ValueError as exc:
        raise SimError(str(exc)) from None


def normalise(values: Mapping[str, object]) -> ShapeValues:
    """Canonical, type-checked copy of a parameter mapping (aliases and pairs expanded)."""
    out: ShapeValues = {}
    for k, v in values.items():
        for c in canonical(k):
            out[c] = check_value(c, v)
    return out


def anticipation(values: ShapeValues, factor: float) -> ShapeValues:
    """A negated, reduced shape vector (5.5): each number's deviation from neutral times
    ``-factor``; states, gaze and the dominant foot are kept; knee bends stay >= 0."""
    out: ShapeValues = {}
    for k, v in values.items():
        key = BY_NAME[k]
        if key.kind != "number" or k in ("GazeFactor", "DominantFoot"):
            out[k] = v
            continue
        n = float(key.neutral)
        x = n - factor * (float(v) - n)
        out[k] = max(0.0, x) if k in ("rKnee", "lKnee") else x
    return out


def perturb(values: ShapeValues, scale: float, rng: np.random.Generator) -> ShapeValues:
    """Small random changes (5.5): each number the set gives moves by ``scale`` times its
    key's perturbation size times a standard normal draw, keeping the pose in its region."""
    out = dict(values)
    for k in sorted(values):
        key = BY_NAME[k]
        if key.kind == "number" and key.vary > 0:
            x = float(values[k]) + scale * key.vary * float(rng.standard_normal())
            out[k] = max(0.0, x) if k in ("rKnee", "lKnee") else x
    return out


def number(values: Mapping[str, Value], name: str) -> float:
    v = values.get(name, BY_NAME[name].neutral)
    return float(v)


def blend(default: Mapping[str, Value], action: Mapping[str, Value]) -> ShapeValues:
    """Table 5.5 (and its natural extension to the other analytic keys): the analytic values
    of an action's shape data with the character's default posture blended in.

    - arm angle to the side: the default's offset is added;
    - arm length: the default is used if it is shorter;
    - arms vertical: if either asks for it;
    - COM offsets, pelvic twist, knee bends: the default's unless the action requests some;
    - every other analytic key: the action's if it has one, else the default's.

    States and amplitudes are not blended here: they are the action's (desired values of the
    optimisation), the default's enter as base joint values (eqs 5.7-5.10).
    """
    out: ShapeValues = {}
    for key in KEYS:
        k = key.name
        if key.rule in ("state", "amplitude"):
            if k in action:
                out[k] = action[k]
            continue
        a, d = action.get(k), default.get(k)
        if key.rule == "add":
            if a is not None or d is not None:
                out[k] = float(a or 0.0) + float(d or 0.0)
        elif key.rule == "shorter":
            vals = [float(x) for x in (a, d) if x is not None]
            if vals:
                out[k] = min(vals)
        elif key.rule == "or":
            if a is not None or d is not None:
                out[k] = bool(a) or bool(d)
        elif key.rule == "com":
            src = action if any(c in action for c in COM_KEYS) else default
            if k in src:
                out[k] = src[k]
        elif key.rule == "knee":
            src = action if ("rKnee" in action or "lKnee" in action) else default
            if k in src:
                out[k] = src[k]
        elif a is not None:
            out[k] = a
        elif d is not None:
            out[k] = d
    return out


def amplitude_vector(values: Mapping[str, Value]) -> np.ndarray:
    """The six optimisation amplitudes (:data:`~aer_robot.sim.shape.spine.AMPLITUDES` order)."""
    return np.array([number(values, k) for k in AMPLITUDES], dtype=np.float64)


def states(values: Mapping[str, Value]) -> tuple[str, str, str, str]:
    """(SagClass, CorClass, ColYState, ColZState) with the neutral states for missing ones."""
    sag, cor, col_y, col_z = (str(values.get(k, BY_NAME[k].neutral))
                              for k in ("SagClass", "CorClass", "ColYState", "ColZState"))
    return sag, cor, col_y, col_z


__all__ = [
    "ALIASES", "BY_NAME", "COM_KEYS", "KEYS", "Key", "ShapeValues", "Value", "amplitude_vector",
    "anticipation", "blend", "canonical", "check_value", "normalise", "number", "perturb",
    "states",
]
