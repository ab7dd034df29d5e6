"""Posture files: the body shape solver's low-level parameters (5.4-5.5, Tables 9.2, 9.4, 9.6).

A posture (``.shp``) is a list of ``Key value`` lines in the thesis's own key names. This
module knows every key, its kind and its aliases, checks values and folds repeated keys
(the later wins, as Table 9.4's two ``LArmAngle`` lines need). The shape solver consumes the
resulting :class:`Posture`; the default-posture blend rules of Table 5.5 live with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, did_you_mean
from aer_robot.formats.ast import PostureEntry, Token
from aer_robot.formats.lexer import parse_number
from aer_robot.formats.posture import read_posture

SPINE_CLASSES: Final = ("LargeS", "LargeC", "SmallS", "SmallC", "Straight")
COLLAR_STATES: Final = ("oppose", "align")


@dataclass(frozen=True)
class PostureKey:
    name: str
    kind: str  # "number", "class", "bool", "collar"
    doc: str
    unit: str = ""


KEYS: Final[tuple[PostureKey, ...]] = (
    PostureKey("SagClass", "class", "sagittal spine shape class (5.4.2)"),
    PostureKey("CorClass", "class", "coronal spine shape class (5.4.2)"),
    PostureKey("SagCentre", "number", "desired sagittal amplitude (penalty centre)", "rad"),
    PostureKey("CorCentre", "number", "desired coronal amplitude (penalty centre)", "rad"),
    PostureKey("TranCentre", "number", "desired transverse amplitude, spread evenly", "rad"),
    PostureKey("SagAmp", "number", "sagittal amplitude", "rad"),
    PostureKey("CorAmp", "number", "coronal amplitude", "rad"),
    PostureKey("TranAmp", "number", "transverse amplitude", "rad"),
    PostureKey("AbXAmp", "number", "abdomen X offset amplitude (eq 5.5; x 0.15 rad per unit)"),
    PostureKey("ColYCentre", "number", "collar-bone forward/back amplitude", ""),
    PostureKey("ColZCentre", "number", "collar-bone up/down amplitude", ""),
    PostureKey("ColYState", "collar", "collars forward/back aligned or opposed (Table 5.3)"),
    PostureKey("ColZState", "collar", "collars up/down aligned or opposed (Table 5.3)"),
    PostureKey("RArmLen", "number", "right wrist-to-shoulder distance, fraction of arm length"),
    PostureKey("LArmLen", "number", "left wrist-to-shoulder distance, fraction of arm length"),
    PostureKey("RArmAngle", "number", "right arm angle out from the side", "deg"),
    PostureKey("LArmAngle", "number", "left arm angle out from the side", "deg"),
    PostureKey("ArmsVertical", "bool", "arms hang vertically when not in use (5.4.5)"),
    PostureKey("rKnee", "number", "right knee bend amplitude", "rad"),
    PostureKey("lKnee", "number", "left knee bend amplitude", "rad"),
    PostureKey("PelvisX", "number", "pelvic sagittal tilt", "rad"),
    PostureKey("PelvisY", "number", "pelvic twist", "rad"),
    PostureKey("PelvisZ", "number", "pelvic coronal tilt", "rad"),
    PostureKey("BalanceX", "number", "forward centre-of-mass offset", "m"),
    PostureKey("BalanceZ", "number", "sideways centre-of-mass offset, positive to the left",
               "m"),
    PostureKey("CentreOfMassX", "number", "forward COM offset, normalised to the support"),
    PostureKey("CentreOfMassZ", "number", "sideways COM offset, normalised, positive left"),
    PostureKey("StanceWidth", "number", "change of the distance between the feet", "m"),
    PostureKey("DominantFoot", "number", "-1 right, 0 both, +1 left carries the weight"),
    PostureKey("LiftFoot", "bool", "lift the free foot off the floor"),
    PostureKey("GazeFactor", "number", "0 head at rest ... 1 head fully toward the target"),
)
ALIASES: Final = {"RArmLength": "RArmLen", "LArmLength": "LArmLen", "TransAmp": "TranAmp",
                  "Collar Z": "ColZState", "Collar Y": "ColYState"}
_BY_NAME: Final = {k.name: k for k in KEYS}


@dataclass(frozen=True)
class Posture:
    """Folded posture values: key -> float, str (class/collar state) or bool."""

    source: str
    values: dict[str, float | str | bool]


def _value(key: PostureKey, tok: Token) -> float | str | bool:
    if key.kind == "number":
        return parse_number(tok, f"a number for {key.name}")
    if key.kind == "bool":
        low = tok.text.lower()
        if low not in ("true", "false", "1", "0"):
            raise InputError(tok.loc, repr(tok.text), f"true or false for {key.name}")
        return low in ("true", "1")
    choices = SPINE_CLASSES if key.kind == "class" else COLLAR_STATES
    if tok.text not in choices:
        raise InputError(tok.loc, repr(tok.text), f"one of {', '.join(choices)}",
                         suggestion=did_you_mean(tok.text, choices))
    return tok.text


def fold_posture(entries: list[PostureEntry], source: str) -> Posture:
    values: dict[str, float | str | bool] = {}
    for e in entries:
        name = ALIASES.get(e.key.text, e.key.text)
        key = _BY_NAME.get(name)
        if key is None:
            raise InputError(e.key.loc, f"posture key {e.key.text!r}", "a posture key",
                             suggestion=did_you_mean(e.key.text, [*_BY_NAME, *ALIASES]))
        if len(e.values) != 1:
            at = e.values[1].loc if len(e.values) > 1 else e.key.loc
            raise InputError(at, f"{len(e.values)} values for {name}", "exactly one value")
        values[name] = _value(key, e.values[0])
    return Posture(source, values)


def load_posture(path: Path) -> Posture:
    return fold_posture(read_posture(path), str(path))
