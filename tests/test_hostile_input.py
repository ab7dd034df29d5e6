"""Hostile input at the boundary (issue 17, points 5-8, 11): the real ``aer`` command on
broken robot configs, plans, scenes, actions, sketches, edits, posture and shape files,
telemetry logs and options.

Each case runs ``aer_robot.cli.main`` in-process on files written into a temporary folder
and asserts the exit code (2: bad input, unless the case says otherwise), that nothing
escaped as a traceback, and that the message names the file (and line where there is one)
and what was expected. A last group runs ``aer`` as a subprocess whose reader goes away
(``aer ... | head``): it must end quietly.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from aer_robot.cli import main

ROBOT_SRC = Path(__file__).resolve().parents[1] / "configs" / "robots" / "aer_torso.toml"


def robot_text() -> str:
    """aer_torso's config made stand-alone (its tension scale file stays behind)."""
    text = ROBOT_SRC.read_text(encoding="utf-8")
    return "\n".join(line for line in text.splitlines() if not line.startswith("scale_file"))


@dataclass(frozen=True)
class Case:
    """One hostile input. ``argv`` may use ``{d}`` (the case's folder), ``{robot}`` (the
    robot TOML after ``robot_sub``) and ``{plan}`` (the good plan after ``plan_mut``).
    ``needles``: text the error must contain (``{d}`` expands; ``{line}`` is the line of the
    robot TOML that ``robot_sub`` changed)."""

    name: str
    argv: tuple[str, ...]
    needles: tuple[str, ...]
    files: dict[str, str | bytes] = field(default_factory=dict)
    robot_sub: tuple[str, str] | None = None
    plan_mut: Callable[[dict[str, Any]], None] | None = None
    code: int = 2
    #: the text of ``robot_sub``'s new lines whose line the error must name (default: all)
    line_of: str | None = None


def first_element(d: dict[str, Any]) -> dict[str, Any]:
    return next(v for v in d["tracks"].values() if v)[0]


def set_first(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def mut(d: dict[str, Any]) -> None:
        first_element(d)[key] = value
    return mut


def drop_first(key: str) -> Callable[[dict[str, Any]], None]:
    def mut(d: dict[str, Any]) -> None:
        del first_element(d)[key]
    return mut


def set_top(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def mut(d: dict[str, Any]) -> None:
        d[key] = value
    return mut


PLAN_NO_SOLVER = ("--no-shape-solver", "-o", "{d}/out.json")
SAMPLE = ("sample", "{plan}", "--rate", "10", "-o", "{d}/t.csv")
BUDGET = ("bus", "budget", "--robot", "{robot}")
PLAN_ON = ("plan", "wave", *PLAN_NO_SOLVER, "--robot", "{robot}")
ROBOT_AT = ("{robot}:{line}",)


def act(name: str, body: str) -> str:
    return f"<Action> {name}\n<Pose>\n{body}\ndof r_elbow_pitch -1\n</Pose>\n</Action>\n"


def scene_of(action_file: str, action: str) -> str:
    return f"actions {action_file}\ntrack a\n  0 {action}\n"


CASES: list[Case] = [
    # ----- robot TOML: [bus] (point 6, 7) ----------------------------------------------
    Case("baud_bps string", BUDGET, (*ROBOT_AT, "baud_bps = 'fast'", "whole number of bit/s"),
         robot_sub=("baud_bps = 2000000", 'baud_bps = "fast"')),
    Case("baud_bps float", BUDGET, (*ROBOT_AT, "whole number"),
         robot_sub=("baud_bps = 2000000", "baud_bps = 1.5e6")),
    Case("baud_bps zero", BUDGET, (*ROBOT_AT, "9600"),
         robot_sub=("baud_bps = 2000000", "baud_bps = 0")),
    Case("control_rate_hz nan", BUDGET, (*ROBOT_AT, "control_rate_hz = nan", "(0, 1000]"),
         robot_sub=("control_rate_hz = 100", "control_rate_hz = nan")),
    Case("control_rate_hz huge", BUDGET, (*ROBOT_AT, "loop rate in Hz"),
         robot_sub=("control_rate_hz = 100", "control_rate_hz = 1e300")),
    Case("return_delay_us negative", BUDGET, (*ROBOT_AT, "return_delay_us = -5", "[0, 508]"),
         robot_sub=("return_delay_us = 0", "return_delay_us = -5")),
    Case("protocol string", BUDGET, (*ROBOT_AT, "1 or 2"),
         robot_sub=("protocol = 2", 'protocol = "2"')),
    # ----- robot TOML: joints -----------------------------------------------------------
    Case("zero_offset_rad nan", BUDGET, (*ROBOT_AT, "zero_offset_rad = nan", "radians"),
         robot_sub=("zero_offset_rad = 0.0", "zero_offset_rad = nan")),
    Case("zero_offset_rad inf", BUDGET, (*ROBOT_AT, "zero_offset_rad = inf"),
         robot_sub=("zero_offset_rad = 0.0", "zero_offset_rad = inf")),
    Case("zero_offset_rad huge", BUDGET, (*ROBOT_AT, "3.14159"),
         robot_sub=("zero_offset_rad = 0.0", "zero_offset_rad = 1e30")),
    Case("servo_id boolean", BUDGET, (*ROBOT_AT, "servo ID"),
         robot_sub=("servo_id = 1\n", "servo_id = true\n")),
    Case("servo_id string", BUDGET, (*ROBOT_AT, "servo ID"),
         robot_sub=("servo_id = 1\n", 'servo_id = "a"\n')),
    Case("direction 2", BUDGET, (*ROBOT_AT, "1 or -1"),
         robot_sub=("direction = 1", "direction = 2")),
    Case("lower_rad -inf", PLAN_ON, (*ROBOT_AT, "lower_rad = -inf", "joint limit"),
         robot_sub=("lower_rad = -0.35", "lower_rad = -inf")),
    Case("lower_rad string", PLAN_ON, (*ROBOT_AT, "lower_rad = 'a'"),
         robot_sub=("lower_rad = -0.35", 'lower_rad = "a"')),
    Case("lower_rad past a turn", PLAN_ON, (*ROBOT_AT, "6.28319"),
         robot_sub=("lower_rad = -0.35", "lower_rad = -40")),
    Case("setpoint margin nan", PLAN_ON, (*ROBOT_AT, "setpoint_margin_rad = nan"),
         robot_sub=("setpoint_margin_rad = 0.1", "setpoint_margin_rad = nan")),
    Case("default tension inf", PLAN_ON, (*ROBOT_AT, "default_tension_nm_per_rad = inf"),
         robot_sub=("default_tension_nm_per_rad = 10.0", "default_tension_nm_per_rad = inf")),
    Case("segment a list", PLAN_ON, (*ROBOT_AT, "segment = []", "segment name"),
         robot_sub=('segment = "abdomen"', "segment = []")),
    Case("zone a number", PLAN_ON, (*ROBOT_AT, "zone = 3"),
         robot_sub=('zone = "torso"', "zone = 3")),
    Case("thesis_dofs past 46", PLAN_ON, (*ROBOT_AT, "0-46"),
         robot_sub=("thesis_dofs = [", "thesis_dofs = [99, ")),
    Case("signal bound nan", PLAN_ON, (*ROBOT_AT, "lower = nan", "finite lower bound"),
         robot_sub=("[segments]", '[[signal]]\nname = "s"\nlower = nan\nupper = 1\n\n[segments]'),
         line_of="lower = nan"),
    Case("signal without bounds", PLAN_ON, ("{robot}", "no lower"),
         robot_sub=("[segments]", '[[signal]]\nname = "s"\n\n[segments]')),
    Case("robot TOML not UTF-8", ("plan", "wave", *PLAN_NO_SOLVER, "--robot", "{d}/bin.toml"),
         ("{d}/bin.toml:1:1", "not UTF-8"), files={"bin.toml": b"\xff\xfe[robot]\n"}),
    Case("robot TOML syntax", ("plan", "wave", *PLAN_NO_SOLVER, "--robot", "{d}/g.toml"),
         ("{d}/g.toml:1:", "valid TOML"), files={"g.toml": "[[[\n"}),
    # ----- plan JSON (points 5, 6, 7) ---------------------------------------------------
    Case("plan tracks a list", SAMPLE, ("{plan}", "tracks = []", "track name"),
         plan_mut=set_top("tracks", [])),
    Case("plan value NaN", SAMPLE, ("{plan}", "value = nan", "finite"),
         plan_mut=set_first("value", float("nan"))),
    Case("plan tension -100", SAMPLE, ("{plan}", "tension[0] = -100", "[0, 1000]"),
         plan_mut=set_first("tension", [-100, -100])),
    Case("plan tension 1e9", SAMPLE, ("{plan}", "tension[0] = 1000000000.0", "[0, 1000]"),
         plan_mut=set_first("tension", [1e9, 1e9])),
    Case("plan damping string", SAMPLE, ("{plan}", "damping[1] = 'x'"),
         plan_mut=set_first("damping", [None, "x"])),
    Case("plan negative duration", SAMPLE, ("{plan}", "duration_s = -1"),
         plan_mut=set_first("duration_s", -1)),
    Case("plan duration 1e12", SAMPLE, ("{plan}", "duration_s = 1000000000000.0", "21600"),
         plan_mut=set_first("duration_s", 1e12)),
    Case("plan hold negative", SAMPLE, ("{plan}", "hold_s = -0.5"),
         plan_mut=set_first("hold_s", -0.5)),
    Case("plan element without start", SAMPLE, ("{plan}", "without 'start_s'"),
         plan_mut=drop_first("start_s")),
    Case("plan short curve", SAMPLE, ("{plan}", "curve = [1]", "four numbers"),
         plan_mut=set_first("curve", [1])),
    Case("plan folding curve", SAMPLE, ("{plan}", "curve", "valid transition curve"),
         plan_mut=set_first("curve", [1e5, 0, 1, 0])),
    Case("plan label a number", SAMPLE, ("{plan}", "label = 3"),
         plan_mut=set_first("label", 3)),
    Case("plan bad offset", SAMPLE, ("{plan}", "offsets[0]"),
         plan_mut=set_first("offsets", [{"kind": "x"}])),
    Case("plan bad provenance", SAMPLE, ("{plan}", "provenance"),
         plan_mut=set_first("provenance", {"a": [[1]]})),
    Case("plan meta a list", SAMPLE, ("{plan}", "meta = []"), plan_mut=set_top("meta", [])),
    Case("plan spacers null", SAMPLE, ("{plan}", "spacers = None"),
         plan_mut=set_top("spacers", None)),
    Case("plan unknown track", SAMPLE, ("{plan}", "track 'nope'"),
         plan_mut=lambda d: d["tracks"].update(nope=[])),
    Case("plan format", SAMPLE, ("{plan}", "not an aer-brep/1 plan"),
         plan_mut=set_top("format", "x")),
    Case("plan unknown robot", SAMPLE, ("{plan}", "robot 'nobot'"),
         plan_mut=set_top("robot", "nobot")),
    Case("plan NaN perform", ("perform", "{plan}", "--robot", "aer_humanoid", "--port",
                              "/dev/null"), ("{plan}", "value = nan"),
         plan_mut=set_first("value", float("nan"))),
    Case("plan not UTF-8", ("sample", "{d}/bad.json", "--rate", "10", "-o", "{d}/t.csv"),
         ("{d}/bad.json", "not UTF-8"), files={"bad.json": b"\xff\xfe{"}),
    Case("plan not JSON", ("explain", "{d}/bad.json", "--dof", "neck_yaw"),
         ("{d}/bad.json:1:", "valid JSON"), files={"bad.json": "{"}),
    # ----- planner limits (point 5) -----------------------------------------------------
    Case("SetDuration ABS 1e9", ("plan", "{d}/a.scene", *PLAN_NO_SOLVER),
         ("{d}/a.act:3:1", "SetDuration", "[0, 21600] s"),
         files={"a.act": act("a", "SetDuration ABS 1e9"), "a.scene": scene_of("a.act", "a")}),
    Case("SetDuration ABS -1", ("plan", "{d}/a.scene", *PLAN_NO_SOLVER),
         ("{d}/a.act:3:1", "SetDuration ABS -1", ">= 0"),
         files={"a.act": act("a", "SetDuration ABS -1"), "a.scene": scene_of("a.act", "a")}),
    Case("SetHoldTime ABS -1", ("plan", "{d}/a.scene", *PLAN_NO_SOLVER),
         ("{d}/a.act:3:1", "SetHoldTime ABS -1"),
         files={"a.act": act("a", "SetHoldTime ABS -1"), "a.scene": scene_of("a.act", "a")}),
    Case("sketch REL -2", ("plan", "wave", "--sketch", "{d}/n.sketch", *PLAN_NO_SOLVER),
         ("{d}/n.sketch:1:1", "SetDuration REL -2", "factor >= 0"),
         files={"n.sketch": "SetDuration {*} REL -2\n"}),
    Case("tension negative", ("plan", "wave", "--sketch", "{d}/t.sketch", *PLAN_NO_SOLVER),
         ("{d}/t.sketch:1:1", "SetTension ABS -1", "tension >= 0"),
         files={"t.sketch": "SetTension {*} ABS -1\n"}),
    Case("tension absurd", ("plan", "wave", "--sketch", "{d}/t.sketch", *PLAN_NO_SOLVER),
         ("{d}/t.sketch:1:1", "[0, 1000] N.m/rad"),
         files={"t.sketch": "SetTension {*} ABS 1e9 nm\n"}),
    Case("tension merge negative", ("plan", "wave", "--sketch", "{d}/t.sketch",
                                    *PLAN_NO_SOLVER),
         ("{d}/t.sketch:1:1", "giving tension -", "merged from"),
         files={"t.sketch": "SetTension {*} ADD -1000\n"}),
    Case("shake absurd", ("plan", "wave", "--sketch", "{d}/s.sketch", *PLAN_NO_SOLVER),
         ("{d}/s.sketch:1:1", "amplitude"), files={"s.sketch": "SetShake {*} ABS 1e300 7\n"}),
    Case("cycle of a million", ("plan", "{d}/c.scene", *PLAN_NO_SOLVER),
         ("{d}/c.scene:3:3", "{d}/c.act:2:1", "at most 100000"),
         files={"c.act": "<Action> c\n<Cycle> 1000000\n<Pose>\ndof r_elbow_pitch -1\n"
                         "</Pose>\n</Cycle>\n</Action>\n", "c.scene": scene_of("c.act", "c")}),
    Case("start past six hours", ("plan", "{d}/s.scene", *PLAN_NO_SOLVER),
         ("{d}/s.scene:2:3", "21600"), files={"s.scene": "track a\n  1e12 wave\n"}),
    # ----- shared files load only inside their folder (point 8) -------------------------
    Case("sketch loads the password file", ("plan", "wave", "--sketch", "{d}/p.sketch",
                                           *PLAN_NO_SOLVER),
         ("{d}/p.sketch:1:30", "outside the file's folder"),
         files={"p.sketch": "SetCharShapeParam {*} 1 load /etc/passwd\n"}),
    Case("sketch climbs out", ("plan", "wave", "--sketch", "{d}/p.sketch", *PLAN_NO_SOLVER),
         ("{d}/p.sketch:1:30", "outside the file's folder"),
         files={"p.sketch": "SetCharShapeParam {*} 1 load ../../../../../etc/passwd\n"}),
    Case("edits posture outside", ("plan", "wave", "--edits", "{d}/e.edits", *PLAN_NO_SOLVER),
         ("{d}/e.edits:1:21", "outside the file's folder"),
         files={"e.edits": "SetPosture {*} load /etc/passwd\n"}),
    Case("edits shape set outside", ("plan", "wave", "--edits", "{d}/e.edits",
                                     *PLAN_NO_SOLVER),
         ("{d}/e.edits:1:16", "outside the file's folder"),
         files={"e.edits": "SetPosture {*} /etc/x.toml 0.5\n"}),
    Case("scene properties outside", ("plan", "{d}/p.scene", *PLAN_NO_SOLVER),
         ("{d}/p.scene:1:16", "outside the file's folder"),
         files={"p.scene": "set properties ../../../../../etc/passwd\ntrack a\n  0 wave\n"}),
    Case("shared sketch in a subfolder loads its posture outside",
         ("plan", "wave", "--sketch", "{d}/sub/p.sketch", *PLAN_NO_SOLVER),
         ("{d}/sub/p.sketch:1:30", "outside the file's folder"),
         files={"sub/p.sketch": "SetCharShapeParam {*} 1 load ../x.shp\n",
                "x.shp": "RArmLen .9\n"}),
    Case("posture file not found", ("plan", "wave", "--sketch", "{d}/p.sketch",
                                    *PLAN_NO_SOLVER),
         ("{d}/p.sketch:1:30", "no posture file 'nothere.shp'"),
         files={"p.sketch": "SetCharShapeParam {*} 1 load nothere.shp\n"}),
    # ----- scenes, actions, sketches (points 6, 11) -------------------------------------
    Case("scene names a missing robot", ("plan", "{d}/r.scene", *PLAN_NO_SOLVER),
         ("{d}/r.scene:1:7", "robot 'nobot'"),
         files={"r.scene": "robot nobot\ntrack a\n  0 wave\n"}),
    Case("scene names a missing sketch", ("plan", "{d}/s.scene", *PLAN_NO_SOLVER),
         ("{d}/s.scene:1:8", "no sketch 'nosk'"),
         files={"s.scene": "sketch nosk\ntrack a\n  0 wave\n"}),
    Case("scene names missing actions", ("plan", "{d}/s.scene", *PLAN_NO_SOLVER),
         ("{d}/s.scene:1:9", "no action file or folder 'nodir/'"),
         files={"s.scene": "actions nodir/\ntrack a\n  0 wave\n"}),
    Case("missing sketch", ("plan", "wave", "--sketch", "nosuch", *PLAN_NO_SOLVER),
         ("nosuch", "no sketch 'nosuch'")),
    Case("action file not UTF-8", ("plan", "{d}/b.scene", *PLAN_NO_SOLVER),
         ("{d}/b.act:1:", "UTF-8"),
         files={"b.act": b"<Action> b\xff\n", "b.scene": "actions b.act\ntrack a\n  0 wave\n"}),
    Case("DOF value overflows", ("plan", "{d}/a.scene", *PLAN_NO_SOLVER),
         ("{d}/a.act:3:19", "finite"),
         files={"a.act": "<Action> a\n<Pose>\ndof r_elbow_pitch 1e400\n</Pose>\n</Action>\n",
                "a.scene": scene_of("a.act", "a")}),
    Case("posture value overflows", ("plan", "wave", "--sketch", "{d}/p.sketch", "-o",
                                     "{d}/o.json"),
         ("bad.shp:1:9", "finite"),
         files={"p.sketch": "SetCharShapeParam {*} 1 load bad.shp\n",
                "bad.shp": "RArmLen 1e400\n"}),
    Case("composite file broken", ("plan", "{d}/p.scene", *PLAN_NO_SOLVER),
         ("{d}/g.props:1:1", "<Composite> NAME"),
         files={"g.props": "<Composite>\n", "p.scene": "set properties g.props\ntrack a\n"
                                                      "  0 wave\n"}),
    # ----- options ----------------------------------------------------------------------
    Case("sample rate nan", ("sample", "{plan}", "--rate", "nan", "-o", "{d}/t.csv"),
         ("--rate", "(0, 10000] Hz")),
    Case("sample rate 1e9", ("sample", "{plan}", "--rate", "1e9", "-o", "{d}/t.csv"),
         ("--rate", "(0, 10000] Hz")),
    Case("sample into a missing folder", ("sample", "{plan}", "--rate", "10", "-o",
                                          "{d}/nodir/t.csv"), ("{d}/nodir/t.csv",)),
    Case("plan into a missing folder", ("plan", "wave", "--no-shape-solver", "-o",
                                        "{d}/nodir/p.json"), ("{d}/nodir/p.json",)),
    Case("explain at nan", ("explain", "{plan}", "--dof", "neck_yaw", "--at", "nan"),
         ("--at", "a time in seconds")),
    Case("shape set unknown", ("shape", "nope", "--intensity", "0.5"),
         ("nope", "no shape set 'nope'")),
    Case("shape intensity 3", ("shape", "keen_reach", "--intensity", "3"),
         ("--intensity", "[0, 1]")),
    Case("shape intensity nan", ("shape", "keen_reach", "--intensity", "nan"),
         ("--intensity", "[0, 1]")),
    Case("shape target nan", ("shape", "keen_reach", "--intensity", "0.5", "--target", "nan",
                              "0", "0"), ("--target", "finite")),
    Case("shape set file broken", ("shape", "{d}/s.toml", "--intensity", "0.5"),
         ("{d}/s.toml", "not valid TOML"), files={"s.toml": "[[[\n"}),
    Case("tension-scale unknown joint", ("tension-scale", "--robot", "aer_torso", "-o",
                                         "{d}/s.toml", "--joints", "nope"),
         ("--joints", "joint 'nope'")),
    # ----- telemetry logs and the bus tools (point 6) -----------------------------------
    Case("telemetry missing", ("telemetry", "{d}/no.log"), ("{d}/no.log", "unreadable log")),
    Case("telemetry garbage", ("telemetry", "{d}/g.log"), ("{d}/g.log:1", "header"),
         files={"g.log": "hello\nworld\n"}),
    Case("telemetry without a header", ("telemetry", "{d}/g.log"), ("{d}/g.log", "header"),
         files={"g.log": "hello"}),
    Case("telemetry joints not a list", ("telemetry", "{d}/g.log"), ("{d}/g.log:1", "joints"),
         files={"g.log": '{"format": "aer-telemetry/1", "joints": 5}\n'}),
    Case("telemetry plot into a missing folder", ("telemetry", "{d}/ok.log", "--plot",
                                                  "{d}/nodir/p.png"), ("--plot", "nodir")),
    Case("telemetry unknown joint", ("telemetry", "{d}/ok.log", "--joints", "nope"),
         ("--joints", "'nope'")),
    Case("servo set abc", ("servo", "set", "goal_position", "abc", "--port", "/dev/null",
                           "--id", "1"), ("VALUE", "abc")),
    Case("servo unknown model", ("servo", "get", "goal_position", "--port", "/dev/null",
                                 "--id", "1", "--model", "XX"), ("--model", "'XX'")),
    Case("scan bad ids", ("scan", "--port", "/dev/null", "--ids", "a-b"),
         ("--ids", "IDs 0-253")),
    Case("scan bad baud", ("scan", "--port", "/dev/null", "--baud", "5"), ("--baud", "9600")),
]

OK_LOG = '{"format": "aer-telemetry/1", "robot": "aer_torso", "joints": ["neck_yaw"], ' \
         '"ids": [1], "rate_hz": 100}\n'


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("plan") / "wave.json"
    assert main(["plan", "wave", "--no-shape-solver", "-o", str(out)]) == 0
    data: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    return data


def test_enough_cases() -> None:
    assert len(CASES) >= 60
    assert len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_input(case: Case, tmp_path: Path, good_plan: dict[str, Any],
                       capsys: pytest.CaptureFixture[str]) -> None:
    d = str(tmp_path)
    for name, content in case.files.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    (tmp_path / "ok.log").write_text(OK_LOG, encoding="utf-8")
    subs = {"{d}": d, "{robot}": str(tmp_path / "robot.toml"), "{plan}": str(tmp_path / "p.json"),
            "{line}": "0"}
    if case.robot_sub is not None:
        old, new = case.robot_sub
        base = robot_text()
        assert old in base, old
        text = base.replace(old, new, 1)
        (tmp_path / "robot.toml").write_text(text, encoding="utf-8")
        mark = case.line_of or new.strip()
        start = text.index(new)  # the changed line: where ``mark`` stands in the new text
        subs["{line}"] = str(text.count("\n", 0, text.index(mark, start)) + 1)
    plan = json.loads(json.dumps(good_plan))
    if case.plan_mut is not None:
        case.plan_mut(plan)
    (tmp_path / "p.json").write_text(json.dumps(plan), encoding="utf-8")

    def expand(s: str) -> str:
        for k, v in subs.items():
            s = s.replace(k, v)
        return s

    rc = main([expand(a) for a in case.argv])
    captured = capsys.readouterr()
    err = captured.err + captured.out  # aer servo reports its option errors on stdout
    assert rc == case.code, err
    assert "Traceback" not in err
    assert "error: " in err, err
    assert "root:" not in err  # never a line of a file outside the shared folders (point 8)
    for needle in case.needles:
        assert expand(needle) in err, (expand(needle), err)


# ---------------------------------------------------------------------------------------
# BrokenPipe: the reader goes away (``aer ... | head``)
# ---------------------------------------------------------------------------------------

PIPED = [
    ("properties",),
    ("properties", "--markdown"),
    ("plan", "wave", "--no-shape-solver", "-o", "{d}/p.json", "--json"),
    ("telemetry", "{d}/ok.log", "--json"),
]


@pytest.mark.parametrize("argv", PIPED, ids=[" ".join(a[:2]) for a in PIPED])
def test_broken_pipe_is_quiet(argv: tuple[str, ...], tmp_path: Path) -> None:
    (tmp_path / "ok.log").write_text(OK_LOG, encoding="utf-8")
    cmd = [sys.executable, "-c", "import sys; from aer_robot.cli import main; "
           "sys.exit(main(sys.argv[1:]))", *(a.replace("{d}", str(tmp_path)) for a in argv)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before the command writes its first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=600) == 0, err
    assert err == ""
