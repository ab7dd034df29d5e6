"""The vocabulary of the body shape solver's low-level parameters (thesis 5.4, Tables 5.3-5.7,
9.2, 9.4, 9.6): the keys, their kinds and ranges, aliases and left/right pairs, and the
checks the planning core applies to a posture or ``Key value`` pair before any solver runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

from aer_robot.errors import InputError, did_you_mean
from aer_robot.formats.ast import Token
from aer_robot.properties.base import (
    parse_number,
)

if TYPE_CHECKING:
    pass


# ---------------------------------------------------------------------------------------
# The low-level parameter vocabulary (5.4, Tables 5.3-5.7, 9.2, 9.4, 9.6)
# ---------------------------------------------------------------------------------------

SPINE_CLASSES: Final = ("LargeS", "LargeC", "SmallS", "SmallC", "Straight")
COLLAR_STATES: Final = ("oppose", "align")
ShapeValue = float | str | bool


@dataclass(frozen=True)
class ShapeKey:
    """One low-level parameter: kind (number, class, collar, bool), neutral value, unit,
    Table 5.5's rule for blending the default posture in, perturbation size (5.5)."""

    name: str
    kind: str
    neutral: ShapeValue
    unit: str
    rule: str
    doc: str
    vary: float = 0.0


SHAPE_KEYS: Final[tuple[ShapeKey, ...]] = (
    ShapeKey("SagClass", "class", "Straight", "", "state", "sagittal spine shape class (5.4.2)"),
    ShapeKey("CorClass", "class", "Straight", "", "state", "coronal spine shape class (5.4.2)"),
    ShapeKey("ColYState", "collar", "align", "", "state", "collars forward/back: align, oppose"),
    ShapeKey("ColZState", "collar", "align", "", "state", "collars up/down: align, oppose"),
    ShapeKey("SagAmp", "number", 0.0, "", "amplitude", "desired sagittal amplitude, + forward",
             0.3),
    ShapeKey("CorAmp", "number", 0.0, "", "amplitude",
             "desired coronal amplitude, + bends toward the character's right", 0.3),
    ShapeKey("TranAmp", "number", 0.0, "", "amplitude",
             "desired transverse amplitude, + twists to the left", 0.3),
    ShapeKey("AbXAmp", "number", 0.0, "", "amplitude",
             "abdomen X offset added to the sagittal shape (eq 5.5), 0.15 rad per unit", 0.3),
    ShapeKey("ColYAmp", "number", 0.0, "", "amplitude", "collar amplitude, + shoulders forward",
             0.3),
    ShapeKey("ColZAmp", "number", 0.0, "", "amplitude", "collar amplitude, + shoulders up", 0.3),
    ShapeKey("RArmLen", "number", 1.0, "", "shorter",
             "right shoulder-to-wrist distance, fraction of the straight arm", 0.04),
    ShapeKey("LArmLen", "number", 1.0, "", "shorter",
             "left shoulder-to-wrist distance, fraction of the straight arm", 0.04),
    ShapeKey("RArmAngle", "number", 0.0, "deg", "add",
             "right arm out from the side (no target) or elbow swivel out (target)", 3.0),
    ShapeKey("LArmAngle", "number", 0.0, "deg", "add",
             "left arm out from the side (no target) or elbow swivel out (target)", 3.0),
    ShapeKey("ArmsVertical", "bool", False, "", "or", "target-less arms hang along the vertical"),
    ShapeKey("rKnee", "number", 0.0, "rad", "knee", "right knee bend", 0.03),
    ShapeKey("lKnee", "number", 0.0, "rad", "knee", "left knee bend", 0.03),
    ShapeKey("PelvisX", "number", 0.0, "rad", "default", "pelvic sagittal tilt, + forward", 0.02),
    ShapeKey("PelvisY", "number", 0.0, "rad", "twist", "pelvic twist, + to the left", 0.03),
    ShapeKey("PelvisZ", "number", 0.0, "rad", "default",
             "pelvic coronal tilt, + raises the left hip", 0.02),
    ShapeKey("CentreOfMassX", "number", 0.0, "", "com",
             "balance offset to the left, +-1 = the usable edge of the support", 0.05),
    ShapeKey("CentreOfMassZ", "number", 0.0, "", "com",
             "balance offset forward, +-1 = the usable edge of the support", 0.05),
    ShapeKey("BalanceX", "number", 0.0, "m", "com", "balance offset forward", 0.002),
    ShapeKey("BalanceZ", "number", 0.0, "m", "com", "balance offset to the left", 0.002),
    ShapeKey("GazeFactor", "number", 0.0, "", "default",
             "0 head as shaped ... 1 head turned fully toward the target"),
    ShapeKey("StanceWidth", "number", 0.0, "m", "default",
             "change of the distance between the feet"),
    ShapeKey("DominantFoot", "number", 0.0, "", "default",
             "-1 right, 0 both, +1 left foot carries the weight"),
    ShapeKey("LiftFoot", "number", 0.0, "m", "default",
             "with one dominant foot: lift the other this high off the floor"),
)
SHAPE_KEY_BY_NAME: Final = {k.name: k for k in SHAPE_KEYS}
#: spellings of the thesis's tables and the posture files folded onto the canonical keys
SHAPE_ALIASES: Final = {
    "SagCentre": "SagAmp", "CorCentre": "CorAmp", "TranCentre": "TranAmp", "TransAmp": "TranAmp",
    "ColYCentre": "ColYAmp", "ColZCentre": "ColZAmp", "AbX": "AbXAmp",
    "CollarY": "ColYState", "CollarZ": "ColZState", "CollarYAmp": "ColYAmp",
    "CollarZAmp": "ColZAmp", "RArmLength": "RArmLen", "LArmLength": "LArmLen",
    "ArmLength": "ArmLen", "LeftKnee": "lKnee", "RightKnee": "rKnee", "KneeBend": "KneeBend",
    "ArmAngle": "ArmAngle",
}
#: keys that set both sides (Table 5.6 writes one arm length, one arm angle, one knee bend)
SHAPE_PAIRS: Final = {"ArmLen": ("RArmLen", "LArmLen"), "ArmAngle": ("RArmAngle", "LArmAngle"),
                      "KneeBend": ("rKnee", "lKnee")}


def canonical_keys(name: str) -> tuple[str, ...]:
    """Canonical key(s) for a written key (spaces and case of the thesis's tables folded:
    ``Collar Y amp`` is ColYAmp); raises KeyError with a message naming the known keys."""
    squashed = name.replace(" ", "")
    n = SHAPE_ALIASES.get(squashed, squashed)
    if n not in SHAPE_KEY_BY_NAME and n not in SHAPE_PAIRS:
        low = {k.lower(): k for k in (*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES)}
        hit = low.get(squashed.lower())
        if hit is not None:
            n = SHAPE_ALIASES.get(hit, hit)
    if n in SHAPE_PAIRS:
        return SHAPE_PAIRS[n]
    if n not in SHAPE_KEY_BY_NAME:
        hint = did_you_mean(name, [*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES])
        raise KeyError(f"unknown shape parameter {name!r}"
                       + (f" (did you mean {hint!r}?)" if hint else ""))
    return (n,)


def check_shape_value(name: str, value: object) -> ShapeValue:
    """Type-check a canonical key's value; raises ValueError naming the key."""
    key = SHAPE_KEY_BY_NAME[name]
    if key.kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"shape parameter {name} = {value!r}: expected a number")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"shape parameter {name} = {value!r}: expected a finite number")
        return v
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"shape parameter {name} = {value!r}: expected true or false")
        return value
    choices = SPINE_CLASSES if key.kind == "class" else COLLAR_STATES
    if value not in choices:
        raise ValueError(f"shape parameter {name} = {value!r}: expected one of {choices}")
    return str(value)


def parse_key_value(key_tok: Token, val_tok: Token) -> dict[str, ShapeValue]:
    try:
        names = canonical_keys(key_tok.text)
    except KeyError as exc:
        hint = did_you_mean(key_tok.text, [*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES])
        raise InputError(key_tok.loc, f"shape parameter {key_tok.text!r}",
                         "a low-level shape parameter (docs/shape.md)", suggestion=hint
                         ) from exc
    out: dict[str, ShapeValue] = {}
    for n in names:
        kind = SHAPE_KEY_BY_NAME[n].kind
        raw: object
        if kind == "number":
            raw = parse_number(val_tok, f"a number for {n}")
            if SHAPE_KEY_BY_NAME[n].unit == "deg" and val_tok.text.endswith("deg"):
                raw = math.degrees(float(raw))  # parse_number turned 'deg' into radians
        elif kind == "bool":
            low = val_tok.text.lower()
            if low not in ("true", "false", "1", "0"):
                raise InputError(val_tok.loc, repr(val_tok.text), f"true or false for {n}")
            raw = low in ("true", "1")
        else:
            raw = val_tok.text
        try:
            out[n] = check_shape_value(n, raw)
        except ValueError:
            choices = SPINE_CLASSES if kind == "class" else COLLAR_STATES
            raise InputError(val_tok.loc, repr(val_tok.text), f"one of {', '.join(choices)}",
                             suggestion=did_you_mean(val_tok.text, choices)) from None
    return out


def posture_values(values: dict[str, float | str | bool]) -> dict[str, ShapeValue]:
    """A posture file's folded values (``aer_robot.posture.Posture.values``) as canonical
    shape keys (``SagCentre`` -> ``SagAmp`` ...)."""
    out: dict[str, ShapeValue] = {}
    for k, v in values.items():
        for n in canonical_keys(k):
            out[n] = check_shape_value(n, v)
    return out
