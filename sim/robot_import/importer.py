"""``aer robot import``: a user's robot model as a robot config (thesis 1.6.2, 7.2, 7.5).

:func:`import_robot` analyses the model (:mod:`aer_robot.sim.robot_import.analyse`), joins
the servo table, and writes ``DIR/N.toml``: joints by role with the model's name, sign and
zero, limits (and where each came from), segments, zones, thesis DOF indices, sites, the bus;
the model is referenced by a relative path and undecided keys are written as comments to fill
in. Then the tension scale beside it (``N.tension.toml``) and a check that it loads.
"""

from __future__ import annotations

import math
import os
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.hardware.dynamixel.errors import DeviceError
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.sim.robot_import.analyse import Analysis, JointDecision, analyse
from aer_robot.sim.robot_import.roles import present_segments, roles, substituted_thesis_dofs
from aer_robot.sim.robot_import.servofile import ServoEntry, read_servo_file
from aer_robot.sim.servos import REHEARSED_MODELS

#: servo models the project does not know -> the nearest one it rehearses (same protocol)
NEAREST_SERVO: Final = {"MX-64": "MX-28", "MX-106": "MX-28", "MX-12": "AX-12A",
                        "AX-18": "AX-12A", "AX-18A": "AX-12A", "XM540-W270": "XM430-W350",
                        "XH430-W350": "XM430-W350", "XL-320": "XL330-M288"}
#: default tension per N.m of servo stall torque (aer_small20: 10 N.m/rad on 4.1 N.m servos)
TENSION_PER_STALL: Final = 2.4
BAUDS: Final = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)


@dataclass
class ImportResult:
    config: Path
    analysis: Analysis
    table: str
    warnings: list[str] = field(default_factory=list)
    missing_roles: list[str] = field(default_factory=list)


def _servo_for(name: str, warnings: list[str]) -> tuple[str, int]:
    try:
        m = servo_model(name)
        if m.name in REHEARSED_MODELS:
            return m.name, m.protocol
        near = {"MX-28(2.0)": "MX-28", "XC330-M288": "XL330-M288"}.get(m.name, "XM430-W350")
        warnings.append(f"servo model {m.name} is not one the rehearsal models: its "
                        f"motor figures are taken from {near}")
        return m.name, m.protocol
    except DeviceError:
        nearest = NEAREST_SERVO.get(name.upper())
        if nearest is None:
            raise InputError(SourceLocation("--servos"), f"servo model {name!r}",
                             f"a known servo model: {sorted(REHEARSED_MODELS)}",
                             suggestion=did_you_mean(name, REHEARSED_MODELS)) from None
        warnings.append(f"servo model {name} is unknown to this project: written as "
                        f"{nearest} (the nearest it knows); check torque and speed before "
                        "performing")
        return nearest, servo_model(nearest).protocol


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _fmt(x: float) -> str:
    return f"{x:.6g}" if x != 0 else "0.0"


def _vec(v: object) -> str:
    return "[" + ", ".join(_fmt(float(x)) for x in v) + "]"  # type: ignore[attr-defined]


def import_robot(model: Path, out_dir: Path, *, name: str | None = None,
                 servos: Path | None = None, servo_model_name: str | None = None,
                 protocol: int | None = None, baud_bps: int | None = None,
                 tension_scale: bool = True) -> ImportResult:
    """Import ``model`` into ``out_dir/NAME.toml`` (see the module docstring)."""
    model = Path(model)
    if servos is not None and servo_model_name is not None:
        raise InputError(SourceLocation("--servos"), "both --servos and --servo-model",
                         "one of them")
    if baud_bps is not None and baud_bps not in BAUDS:
        raise InputError(SourceLocation("--baud"), f"baud {baud_bps}", f"one of {BAUDS}")
    table = read_servo_file(servos) if servos is not None else {}
    limits = {k: v.limits_rad for k, v in table.items() if v.limits_rad is not None}
    a = analyse(model, servo_limits=limits)
    warnings = list(a.warnings)
    stem = model.stem
    if stem.lower() in ("scene", "model", "robot", "main") and len(a.loaded.files) > 1:
        # a scene file: the robot is the file it includes
        stem = next((f.stem for f in a.loaded.files if f.suffix == ".xml"
                     and f != a.loaded.path), stem)
    robot_name = name or stem.lower().replace(" ", "_").replace("-", "_")
    if not robot_name.replace("_", "").isalnum():
        raise InputError(SourceLocation("--name"), f"name {robot_name!r}",
                         "letters, digits and underscores")
    out_dir.mkdir(parents=True, exist_ok=True)
    config = out_dir / f"{robot_name}.toml"
    rel_model = Path(os.path.relpath(model.resolve(), out_dir.resolve())).as_posix()

    # servos: from the table, or one model for all with IDs in joint order
    entries: dict[str, tuple[int | None, str | None, int, float]] = {}
    protocols: set[int] = set()
    for i, d in enumerate(a.joints):
        if d.model_joint in table:
            e: ServoEntry = table[d.model_joint]
            mname, proto = _servo_for(e.model, warnings)
            protocols.add(proto)
            direction = e.direction * d.sign
            zero = _wrap(e.direction * (d.zero_rad + e.offset_rad))
            entries[d.model_joint] = (e.servo_id, mname, direction, zero)
        elif servo_model_name is not None:
            mname, proto = _servo_for(servo_model_name, warnings)
            protocols.add(proto)
            entries[d.model_joint] = (i + 1, mname, d.sign, _wrap(d.zero_rad))
        else:
            entries[d.model_joint] = (None, None, d.sign, _wrap(d.zero_rad))
    if table:
        unknown = sorted(set(table) - {d.model_joint for d in a.joints})
        if unknown:
            warnings.append(f"{servos}: servo entries {unknown} name no joint of the model")
    bus_protocol = protocol or (protocols.pop() if len(protocols) == 1 else 2)
    if protocols and len(protocols) > 1:
        warnings.append("the servos mix Protocol 1 and 2: one bus per protocol is needed")
    # a joint without a role keeps the model's name, sanitised
    used: set[str] = set()
    track: dict[str, str] = {}
    for d in a.joints:
        n = d.role or "".join(c if c.isalnum() else "_" for c in d.model_joint).lower()
        if n in used or (d.role is None and n in roles()):
            n = f"model_{n}"
        used.add(n)
        track[d.model_joint] = n
    stalls = [servo_model(e[1]).motor.stall_torque_nm for e in entries.values() if e[1]]
    default_tension = round(TENSION_PER_STALL * statistics.median(stalls), 1) if stalls \
        else 4.0
    present = {d.role for d in a.joints if d.role}
    thesis, unserved = substituted_thesis_dofs(present)
    segments = present_segments(present)
    table_roles = roles()
    lines: list[str] = [
        f"# {robot_name}: imported by 'aer robot import' from {model.name}",
        "# (docs/guides/robot-config.md). The model is read where it lies and edited only at",
        "# load time (sim/robot_import/edit.py): joints renamed to their roles, signs and zeros",
        "# applied, sites added, actuators replaced. role angle = model_sign * (model angle -",
        "# model_zero_rad). Lines starting '# FILL IN' are what the importer could not decide.",
        "",
        "[robot]",
        f'name = "{robot_name}"',
        f'model = "{rel_model}"   # relative to this file',
        f"floating_base = {'true' if a.floating_base else 'false'}",
        "setpoint_margin_rad = 0.1",
        "",
        "[model]   # load-time edits of the model's root (the file itself is never written)",
        f'root_body = "{a.root_body}"',
        f"add_free_joint = {'true' if a.add_free_joint else 'false'}",
        f"root_quat = {_vec(a.root_quat)}   # turns the model into x forward, y left, z up",
        f"root_pos = {_vec(a.root_pos)}",
        "",
        "[bus]",
        f"protocol = {bus_protocol}",
        f"baud_bps = {baud_bps or 1_000_000}",
        "return_delay_us = 0",
        "control_rate_hz = 100",
        "",
        "[ground]",
        "friction = 1.0",
        "",
        "[tension]",
        f"default_tension_nm_per_rad = {default_tension:g}   # {TENSION_PER_STALL:g} x the "
        "servos' stall torque per rad",
        "thesis_tension_unit_nm_per_rad = 0.03",
        "default_damping_ratio = 0.1",
    ]
    if tension_scale:
        lines.append(f'scale_file = "{robot_name}.tension.toml"')
    lines += ["", "[segments]"]
    for seg, parent in segments.items():
        lines.append(f'{seg} = "{parent}"')
    extra_seg = {d.limb for d in a.joints if d.role is None}
    for d in a.joints:
        if d.role is None and d.limb not in segments:
            pass
    for d in sorted(a.joints, key=lambda x: x.model_order):
        lines.append("")
        role = table_roles.get(d.role) if d.role else None
        if role is None:
            lines.append(f"# FILL IN: model joint {d.model_joint!r} ({d.limb}"
                         f"{', ' + d.note if d.note else ''}) has no role; rename it to a "
                         "role (docs/formats.md, the DOF table) or keep it as an extra joint")
        sid, smodel, direction, zero = entries[d.model_joint]
        lines.append("[[joint]]")
        lines.append(f'name = "{track[d.model_joint]}"')
        lines.append(f'model_joint = "{d.model_joint}"')
        lines.append(f"model_sign = {d.sign}")
        lines.append(f"model_zero_rad = {_fmt(d.zero_rad)}")
        seg = role.segment if role else ("pelvis" if d.limb == "trunk" else next(
            (s for s in segments if s.startswith(d.limb[:2]) and s != "pelvis"), "pelvis"))
        zone = role.zone if role else {"head": "head", "trunk": "torso"}.get(
            d.limb, "arms" if d.limb.endswith("arm") else "lower_body")
        side = role.side if role else {"l": "left", "r": "right"}.get(d.limb[0], "")
        lines.append(f'segment = "{seg}"')
        lines.append(f'zone = "{zone}"')
        lines.append(f'side = "{side}"')
        if role:
            lines.append(f'thesis_axis = "{role.thesis_axis}"')
            lines.append(f"thesis_dofs = {list(thesis[role.name])}")
        lo, hi = float(d.lower_rad or -1.0), float(d.upper_rad or 1.0)
        lines.append(f"lower_rad = {_fmt(lo)}   # limits from the {d.limit_source}")
        lines.append(f"upper_rad = {_fmt(hi)}")
        rest = 0.0 if lo <= 0.0 <= hi else (lo if abs(lo) < abs(hi) else hi)
        lines.append(f"rest_rad = {_fmt(rest)}")
        if sid is not None:
            lines.append(f"servo_id = {sid}")
            lines.append(f'servo_model = "{smodel}"')
        else:
            lines.append("# FILL IN: servo_id = ?   (or import with --servos / --servo-model)")
            lines.append('# FILL IN: servo_model = "?"')
        lines.append(f"direction = {direction}")
        lines.append(f"zero_offset_rad = {_fmt(zero)}")
        lines.append(f"# confidence {d.confidence:.2f}")
    _ = extra_seg
    for s in a.sites:
        if s.found:
            continue
        lines += ["", "[[site]]", f'name = "{s.name}"', f'body = "{s.body}"',
                  f"pos = {_vec(s.pos)}", f"quat = {_vec(s.quat)}"]
        if s.sole_half_m is not None:
            lines.append(f"sole_half_m = {_vec(s.sole_half_m)}   # a sole box: the model has none")
    if a.floating_base and {"l_knee_pitch", "r_knee_pitch"} <= present:
        for sig, unit, lo, hi, desc in (
                ("balance_x_m", "m", -0.03, 0.03, "desired centre-of-mass offset, forward"),
                ("balance_y_m", "m", -0.04, 0.04, "desired centre-of-mass offset, left"),
                ("l_knee_bend_rad", "rad", 0.0, 1.5, "requested left knee bend"),
                ("r_knee_bend_rad", "rad", 0.0, 1.5, "requested right knee bend")):
            lines += ["", "[[signal]]", f'name = "{sig}"', f'unit = "{unit}"', "default = 0.0",
                      f"lower = {lo}", f"upper = {hi}", f'description = "{desc}"']
    lines += ["", "[pose.rest]", ""]
    config.write_text("\n".join(lines), encoding="utf-8")
    missing = [r for r in unserved]
    if missing:
        warnings.append("roles without a joint or a substitute: " + ", ".join(missing))
    result = ImportResult(config=config, analysis=a, table=_table(a, track, entries),
                          warnings=warnings, missing_roles=missing)
    if tension_scale:
        _write_scale(config, robot_name, result, default_tension)
    return result


def _write_scale(config: Path, robot_name: str, result: ImportResult,
                 default_tension: float) -> None:
    scale = config.with_name(f"{robot_name}.tension.toml")
    # a first scale of the default levels, so the config loads; 'aer tension-scale' refines it
    from aer_robot.skeleton import TENSION_LEVELS

    lines = [f"# {robot_name}: tension levels (N.m/rad). Calibrate with",
             f"#   aer tension-scale --robot {config.name} -o {scale.name}", ""]
    for d in result.analysis.joints:
        if d.role is None:
            continue
        lines.append(f"[joint.{d.role}]")
        for level, mult in TENSION_LEVELS.items():
            lines.append(f"{level} = {default_tension * mult:g}")
        lines.append("")
    scale.write_text("\n".join(lines), encoding="utf-8")


def _table(a: Analysis, track: dict[str, str],
           entries: dict[str, tuple[int | None, str | None, int, float]]) -> str:
    rows = [("model joint", "role", "sign", "zero", "limits", "from", "servo", "sure")]
    for d in a.joints:
        sid, smodel, _, _ = entries[d.model_joint]
        rows.append((d.model_joint, track[d.model_joint] if d.role else "? (" +
                     track[d.model_joint] + ")", f"{d.sign:+d}", f"{math.degrees(d.zero_rad):.0f}°",
                     f"{d.lower_rad:.2f}..{d.upper_rad:.2f}", d.limit_source,
                     f"{sid} {smodel}" if sid is not None else "?", _sure(d)))
    for s in a.sites:
        rows.append((f"site {s.name}", s.body, "", "", "", "model" if s.found else "added", "",
                     ""))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in rows)


def _sure(d: JointDecision) -> str:
    return "high" if d.confidence >= 0.9 else "medium" if d.confidence >= 0.6 else "low"


__all__ = ["ImportResult", "import_robot"]
