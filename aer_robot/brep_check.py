"""The plan JSON check and the plan limits (thesis 7.2, the BRep read back).

:func:`check_plan_json` checks every field of an ``aer-brep/1`` document before a
:class:`~aer_robot.brep.BRep` is built from it: each error names the file and the field
(``tracks.r_elbow_pitch[3].tension[0]``) and what was expected. The limits bound what one
plan may hold (docs/formats.md "Limits"). Re-exported by :mod:`aer_robot.brep`.
"""

from __future__ import annotations

import math
from typing import Any, Final

from aer_robot.curves import Hermite2D, OffsetCurve
from aer_robot.errors import CurveError, InputError, SourceLocation, did_you_mean
from aer_robot.skeleton import Skeleton

#: the plan JSON format (docs/plan-format.md)
FORMAT: Final = "aer-brep/1"

#: the most transition elements (all tracks and spacers) a plan may hold: about 20 minutes
#: of every joint of a 40-DOF robot moving to a new pose every half second. The planner
#: checks the script against it before laying anything out (docs/formats.md "Limits").
MAX_PLAN_ELEMENTS: Final = 100_000
#: the longest plan, s (six hours: a whole day's installation in one plan)
MAX_PLAN_DURATION_S: Final = 6 * 3600.0
#: the largest tension or damping a plan may hold, N.m/rad (N.m.s/rad)
MAX_PLAN_TENSION_NM_PER_RAD: Final = 1000.0
#: the largest offset-curve amplitude (rad or the signal's unit) and frequency (Hz)
MAX_OFFSET_AMPLITUDE: Final = 2 * math.pi
MAX_OFFSET_FREQUENCY_HZ: Final = 1000.0


class _PlanCheck:
    """The checks of :func:`check_plan_json`, each error naming the file and the field
    (``tracks.r_elbow_pitch[3].tension[0]``) and what was expected."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, value: Any, expected: str) -> InputError:
        shown = repr(value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        return InputError(SourceLocation(self.source), f"{where} = {shown}", expected)

    def kind(self, where: str, value: Any, typ: type | tuple[type, ...], expected: str) -> Any:
        if (isinstance(value, bool) and typ is not bool) or not isinstance(value, typ):
            raise self.fail(where, value, expected)
        return value

    def number(self, where: str, value: Any, low: float = -math.inf, high: float = math.inf,
               *, optional: bool = False, what: str = "a number") -> float | None:
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and low <= value <= high):
            rng = f" in [{low:g}, {high:g}]" if math.isfinite(low) and math.isfinite(high) \
                else f" >= {low:g}" if math.isfinite(low) else ""
            raise self.fail(where, value, f"{what} (finite{rng}" +
                            (", or null)" if optional else ")"))
        return float(value)

    def pair(self, where: str, value: Any, high: float, what: str) -> None:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(where, value, f"[start, end]: each a {what} or null")
        for i, v in enumerate(value):
            self.number(f"{where}[{i}]", v, 0.0, high, optional=True, what=what)

    def element(self, where: str, e: Any, low: float, high: float) -> float:
        if not isinstance(e, dict):
            raise self.fail(where, e, "a transition element (a JSON object)")
        missing = [k for k in ("label", "action_id", "start_s", "duration_s", "hold_s", "value",
                               "curve", "tension", "damping", "offsets", "tags", "base",
                               "provenance") if k not in e]
        if missing:
            raise InputError(SourceLocation(self.source), f"{where} without {missing[0]!r}",
                             "every key of a transition element (docs/plan-format.md)")
        label = self.kind(f"{where}.label", e["label"], dict,
                          "a label {action, cycle, pose, dof, rep}")
        for k, typ in (("action", str), ("cycle", int), ("pose", int), ("dof", str),
                       ("rep", int)):
            if k not in label:
                raise self.fail(f"{where}.label", label, f"a label with {k!r}")
            self.kind(f"{where}.label.{k}", label[k], typ,
                      "a string" if typ is str else "a whole number")
        self.kind(f"{where}.action_id", e["action_id"], int, "a whole number")
        lim = MAX_PLAN_DURATION_S
        start = self.number(f"{where}.start_s", e["start_s"], -lim, lim, what="seconds")
        d = self.number(f"{where}.duration_s", e["duration_s"], 0.0, lim,
                        what="a duration in seconds")
        h = self.number(f"{where}.hold_s", e["hold_s"], 0.0, lim, what="a hold in seconds")
        self.number(f"{where}.value", e["value"], low, high, optional=True,
                    what="a value within the track's set points")
        curve = e["curve"]
        if not isinstance(curve, list) or len(curve) != 4:
            raise self.fail(f"{where}.curve", curve, "[tR0, pR0, tR1, pR1]: four numbers")
        for i, v in enumerate(curve):
            self.number(f"{where}.curve[{i}]", v, -1e6, 1e6, what="a tangent")
        try:
            Hermite2D(*curve)
        except CurveError as exc:
            raise self.fail(f"{where}.curve", curve, f"a valid transition curve ({exc})"
                            ) from None
        self.pair(f"{where}.tension", e["tension"], MAX_PLAN_TENSION_NM_PER_RAD,
                  "tension in N.m/rad")
        self.pair(f"{where}.damping", e["damping"], MAX_PLAN_TENSION_NM_PER_RAD,
                  "damping in N.m.s/rad")
        offsets = self.kind(f"{where}.offsets", e["offsets"], list, "a list of offset curves")
        for i, o in enumerate(offsets):
            w = f"{where}.offsets[{i}]"
            self.kind(w, o, dict, "an offset curve {kind, amplitude, frequency_hz, ...}")
            unknown = set(o) - {"kind", "amplitude", "frequency_hz", "phase_rad", "envelope"}
            if unknown or "amplitude" not in o or "frequency_hz" not in o:
                raise self.fail(w, o, "kind, amplitude, frequency_hz, phase_rad, envelope")
            self.kind(f"{w}.kind", o.get("kind", "sine"), str, "an offset kind ('sine')")
            self.number(f"{w}.amplitude", o["amplitude"], -MAX_OFFSET_AMPLITUDE,
                        MAX_OFFSET_AMPLITUDE, what="an amplitude")
            self.number(f"{w}.frequency_hz", o["frequency_hz"], 0.0, MAX_OFFSET_FREQUENCY_HZ,
                        what="a frequency in Hz")
            self.number(f"{w}.phase_rad", o.get("phase_rad", 0.0), -1e6, 1e6, what="radians")
            self.kind(f"{w}.envelope", o.get("envelope", True), bool, "true or false")
            try:
                OffsetCurve(**o)
            except CurveError as exc:
                raise self.fail(w, o, f"a valid offset curve ({exc})") from None
        self.kind(f"{where}.tags", e["tags"], dict, "an object of planner tags")
        base = e["base"]
        if not isinstance(base, list) or len(base) != 2:
            raise self.fail(f"{where}.base", base, "[duration_s, hold_s] of the base layout")
        for i, v in enumerate(base):
            self.number(f"{where}.base[{i}]", v, 0.0, lim, optional=True, what="seconds")
        prov = self.kind(f"{where}.provenance", e["provenance"], dict,
                         "an object: attribute -> list of [property, channel, level, params]")
        for k, entries in prov.items():
            if not isinstance(entries, list) or not all(
                    isinstance(x, list) and len(x) == 4 and all(isinstance(s, str) for s in x)
                    for x in entries):
                raise self.fail(f"{where}.provenance.{k}", entries,
                                "a list of [property, channel, level, params] strings")
        assert start is not None and d is not None and h is not None
        return start + d + h


def check_plan_json(data: Any, skeleton: Skeleton, source: str = "<plan>") -> None:
    """Check a parsed ``aer-brep/1`` plan before anything is built from it: its format and
    robot, every track a DOF or signal of ``skeleton``, every element complete, every
    number finite and in range (values within the track's set points, tensions and
    damping in [0, MAX_PLAN_TENSION_NM_PER_RAD], durations and holds >= 0), at most
    MAX_PLAN_ELEMENTS elements and MAX_PLAN_DURATION_S seconds. Raises
    :class:`~aer_robot.errors.InputError` naming ``source`` and the field."""
    c = _PlanCheck(source)
    c.kind("the plan", data, dict, f"an {FORMAT} plan (a JSON object)")
    if data.get("format") != FORMAT:
        raise InputError(SourceLocation(source), f"format = {data.get('format')!r}: not an "
                         f"{FORMAT} plan", f"format = {FORMAT!r}")
    if data.get("robot") != skeleton.robot:
        raise InputError(SourceLocation(source), f"a plan for robot {data.get('robot')!r}",
                         f"a plan for {skeleton.robot!r}, the robot it is loaded for")
    tracks = c.kind("tracks", data.get("tracks"), dict,
                    "an object: track name -> list of transition elements")
    spacers = c.kind("spacers", data.get("spacers", []), list, "a list of spacer elements")
    c.kind("warnings", data.get("warnings", []), list, "a list of strings")
    c.kind("meta", data.get("meta", {}), dict, "an object")
    rest = c.kind("rest", data.get("rest", {}), dict, "an object: track name -> rest value")
    for name, v in rest.items():
        if name not in skeleton.track_index_map:
            raise InputError(SourceLocation(source), f"rest.{name}",
                             f"a DOF or signal of robot {skeleton.robot}",
                             suggestion=did_you_mean(name, skeleton.track_names))
        lo, hi = skeleton.limits(name)
        if (not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                or not lo - 1e-9 <= v <= hi + 1e-9):
            raise InputError(SourceLocation(source), f"rest.{name} = {v!r}",
                             f"a number within {name}'s limits [{lo:g}, {hi:g}]")
    n = len(spacers)
    for name, elements in tracks.items():
        if name not in skeleton.track_index_map:
            hint = did_you_mean(name, skeleton.track_names)
            raise InputError(SourceLocation(source), f"track {name!r}",
                             f"a DOF or signal of robot {skeleton.robot}", suggestion=hint)
        c.kind(f"tracks.{name}", elements, list, "a list of transition elements")
        n += len(elements)
    if n > MAX_PLAN_ELEMENTS:
        raise InputError(SourceLocation(source), f"{n} transition elements",
                         f"at most {MAX_PLAN_ELEMENTS} in one plan (docs/formats.md, Limits)")
    end_s = 0.0
    for name, elements in tracks.items():
        if skeleton.is_signal(name):
            s = skeleton.signal(name)
            low, high = s.lower - 1e-9, s.upper + 1e-9
        else:
            d = skeleton.dof(name)
            low, high = d.theta_low_rad, d.theta_high_rad
        for i, e in enumerate(elements):
            end_s = max(end_s, c.element(f"tracks.{name}[{i}]", e, low, high))
    for i, e in enumerate(spacers):
        end_s = max(end_s, c.element(f"spacers[{i}]", e, -math.inf, math.inf))
    if end_s > MAX_PLAN_DURATION_S:
        raise InputError(SourceLocation(source), f"a plan of {end_s:g} s",
                         f"at most {MAX_PLAN_DURATION_S:g} s (docs/formats.md, Limits)")
