"""A command line that explains itself (issue 15, point 6): ``aer --version``, ``aer list``,
``aer properties NAME``, help and defaults on every option, one naming of output options
(``-o/--out``, ``-o -`` for text on standard output, the old names hidden but accepted),
``compare`` in ``rehearse``'s mode, ``--json`` on scan/perform/live, scan and servo with
``--robot`` and the rates they tried, progress and written paths, the set-up's one summary
line, clamps per joint and reason, the servo mode's table, a take's numbers without float
noise, docs/live.md on the gamepad.

Real commands through :func:`aer_robot.cli.main`; the hardware ones on the emulated bus
(the real dynamixel-sdk on a pseudo-terminal, lockstep)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

import aer_robot
from aer_robot.cli import build_parser, main
from aer_robot.cli.common import HIDDEN_ALIASES
from aer_robot.hardware.emulator import emulated_port
from aer_robot.hardware.testing import write_rig

#: names output options had before ``-o/--out``: still accepted, never listed in --help
OLD_OUTPUT_NAMES = ("--output", "--report", "--render", "--record", "--telemetry")


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("aer",)
          ) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, (*path, name))


def _options(parser: argparse.ArgumentParser) -> Iterator[argparse.Action]:
    for a in parser._actions:
        if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            yield a


# --- --version, list, properties NAME ---------------------------------------------------

def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"aer {aer_robot.__version__}"


@pytest.mark.parametrize(("kind", "expected"), [
    ("scenes", {"greeting", "wave", "twist"}), ("actions", {"wave", "bow", "beckon"}),
    ("sketches", {"old_man", "energetic", "dejected"}),
    ("robots", {"aer_humanoid", "aer_torso", "aer_small20"}),
    ("shapesets", {"keen_reach", "recoil"}),
])
def test_list_prints_one_name_a_line(kind: str, expected: set[str],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list", kind]) == 0
    names = capsys.readouterr().out.splitlines()
    assert expected <= set(names), names
    assert names == sorted(set(names)) and all(n and " " not in n for n in names)
    assert not any(n.endswith(".tension") for n in names)  # tension scales are no robots
    assert main(["list", kind, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [row["name"] for row in table] == names
    assert all(Path(row["file"]).is_file() for row in table)


def test_listed_names_are_what_the_commands_accept(capsys: pytest.CaptureFixture[str]
                                                   ) -> None:
    """Every listed scene plans by name on the command line (here: the first two)."""
    assert main(["list", "scenes"]) == 0
    for name in capsys.readouterr().out.split()[:2]:
        assert main(["plan", name, "-o", "-", "--no-shape-solver", "--allow-missing"]) == 0
        assert json.loads(capsys.readouterr().out)["dofs"]


def test_properties_name_prints_that_property(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["properties", "SetShake"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("SetShake\n") and "amplitude" in out and "frequency_hz" in out
    assert "SetTension" not in out
    assert main(["properties", "SetShake", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == "SetShake" and [p["name"] for p in info["params"]][:1] == [
        "amplitude"]
    assert main(["properties", "SetShak"]) == 2
    assert "did you mean 'SetShake'" in capsys.readouterr().err


# --- help on every option ---------------------------------------------------------------

def test_every_option_has_help_and_shows_its_default() -> None:
    missing: list[str] = []
    silent: list[str] = []
    parsers = list(_walk(build_parser()))
    assert len(parsers) > 20  # every subcommand, nested ones (bus, robot) included
    for path, parser in parsers:
        formatter = parser._get_formatter()
        for a in _options(parser):
            where = f"{' '.join(path)} {'/'.join(a.option_strings) or a.dest}"
            if not a.help or a.help is argparse.SUPPRESS:
                missing.append(where)
                continue
            shown = formatter._get_help_string(a) or ""
            if a.default not in (None, False, [], argparse.SUPPRESS) and a.option_strings \
                    and "default" not in shown.lower():
                silent.append(f"{where} (default {a.default!r})")
    assert not missing, f"options without help: {missing}"
    assert not silent, f"options whose help does not show the default: {silent}"


def test_defaults_appear_in_the_rendered_help() -> None:
    helps = {" ".join(path): p.format_help() for path, p in _walk(build_parser())}
    assert "(default: 1)" in helps["aer perform"]  # --loops
    assert "(default: 0.1)" in helps["aer perform"]  # --watchdog
    assert "(default: dynamic)" in helps["aer compare"]
    assert "(default: antagonistic)" in helps["aer rehearse"]
    assert "(default: greeting)" not in helps["aer demo"]  # its help already says it


# --- one naming of output options -------------------------------------------------------

def test_outputs_are_o_out_and_the_old_names_are_hidden() -> None:
    for path, parser in _walk(build_parser()):
        formatter = parser._get_formatter()
        usage = parser.format_usage()
        for a in _options(parser):
            listed = formatter._format_action_invocation(a)  # the option's line in --help
            assert not any(o in listed.replace(",", " ").split() for o in OLD_OUTPUT_NAMES
                           ), (path, listed)
            old = [s for s in a.option_strings if s in OLD_OUTPUT_NAMES]
            if old:
                # the primary output is -o/--out; rehearse's video file is --video
                assert ("-o" in a.option_strings and "--out" in a.option_strings) or (
                    a.option_strings == ["--video", "--render"]), (path, a)
                assert set(old) <= set(getattr(a, HIDDEN_ALIASES, ())), (path, old)
                assert all(f"formerly {o}" in (a.help or "") for o in old), (path, a.help)
        assert not any(o in usage.replace("[", " ").split() for o in OLD_OUTPUT_NAMES), usage


def test_old_output_names_still_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    assert main(["plan", "greeting", "--output", str(old)]) == 0
    assert main(["plan", "greeting", "--out", str(new)]) == 0
    assert old.read_text() == new.read_text()
    args = build_parser().parse_args(["rehearse", "greeting", "--report", "r", "--render",
                                      "v.mp4"])
    assert (str(args.report), str(args.render)) == ("r", "v.mp4")
    args = build_parser().parse_args(["perform", "x", "--robot", "r", "--port", "p",
                                      "--telemetry", "run.tel"])
    assert str(args.telemetry) == "run.tel"
    args = build_parser().parse_args(["live", "greeting", "--record", "take"])
    assert str(args.record) == "take"
    assert "old.json" in capsys.readouterr().out


def test_o_dash_writes_text_to_standard_output(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "greeting", "-o", "-"]) == 0
    cap = capsys.readouterr()
    plan = json.loads(cap.out)  # standard output is the plan alone
    assert plan["dofs"] and "planned greeting" in cap.err and "standard output" in cap.err
    assert not Path("-").exists()
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    assert main(["sample", str(path), "--rate", "10", "-o", "-"]) == 0
    cap = capsys.readouterr()
    rows = cap.out.splitlines()
    assert rows[0].startswith("t,") and len(rows) > 100 and "samples" in cap.err
    assert main(["shape", "keen_reach", "--intensity", "0.5", "-o", str(tmp_path / "k.shp")
                 ]) == 0
    assert f"wrote {tmp_path / 'k.shp'}" in capsys.readouterr().out
    assert (tmp_path / "k.shp").read_text().startswith("# keen_reach")


# --- compare in rehearse's mode, with progress ------------------------------------------

def test_compare_rehearses_in_rehearse_mode(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    p = build_parser()
    rehearse = p.parse_args(["rehearse", "greeting"])
    compare = p.parse_args(["compare", "greeting", "-o", str(tmp_path)])
    assert compare.mode == rehearse.mode == "dynamic"
    out = tmp_path / "cmp"
    assert main(["compare", "wave", "--sketch", "energetic", "-o", str(out),
                 "--no-video"]) == 0
    cap = capsys.readouterr()
    table = json.loads((out / "compare.json").read_text())
    assert table["mode"] == "dynamic"
    # a dynamic rehearsal lags the plan: the tracking column is no longer all zeros
    assert all(v["tracking_rms_rad"] > 1e-4 for v in table["variants"]), table
    # progress on standard error: each variant, then each file as it is written
    assert "rehearsing variant 1/2 (dynamic): base" in cap.err
    assert "rehearsing variant 2/2 (dynamic): sketch energetic" in cap.err
    for name in ("compare_sheet.png", "compare.md", "compare.json"):
        assert f"wrote {out / name}" in cap.err
    assert "| base |" in cap.out and "rehearsing" not in cap.out


# --- --json everywhere ------------------------------------------------------------------

@pytest.mark.parametrize("command", [["scan", "--port", "P"],
                                     ["perform", "x", "--robot", "r", "--port", "P"],
                                     ["live", "greeting"]])
def test_summaries_have_json(command: list[str]) -> None:
    assert build_parser().parse_args([*command, "--json"]).json is True


# --- scan and servo: --robot, the rates tried, --all-bauds ------------------------------

@pytest.fixture
def rig_2mbps(tmp_path: Path) -> Iterator[tuple[str, Path, Path]]:
    """A three-servo rig whose bus runs at 2 Mbps (aer_humanoid's rate), emulated."""
    robot, scene = write_rig(tmp_path / "rig", baud_bps=2_000_000)
    with emulated_port(robot) as port:
        yield port, robot, scene


def test_scan_says_which_bauds_it_tried(rig_2mbps: tuple[str, Path, Path],
                                        capsys: pytest.CaptureFixture[str]) -> None:
    port, robot, _ = rig_2mbps
    assert main(["scan", "--port", port]) == 1
    out = capsys.readouterr().out
    assert "no servos found" in out and "1000000 bit/s" in out, out
    assert "--all-bauds" in out and "--robot" in out
    assert main(["scan", "--port", port, "--robot", str(robot)]) == 0
    out = capsys.readouterr().out
    assert "Protocol 2 2000000 bit/s: ID   1 XM430-W350" in out
    assert "ID   3 XL430-W250" in out
    assert main(["scan", "--port", port, "--all-bauds", "--json"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert 9600 in found["bauds_tried"] and 4_000_000 in found["bauds_tried"]
    assert {(s["id"], s["baud_bps"]) for s in found["servos"]} == {
        (1, 2_000_000), (2, 2_000_000), (3, 2_000_000)}
    assert found["hint"] is None


def test_servo_uses_the_robots_rate_and_hints_without_it(
        rig_2mbps: tuple[str, Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    port, robot, _ = rig_2mbps
    assert main(["servo", "get", "--port", port, "--id", "1", "present_temperature"]) == 4
    err = capsys.readouterr().err
    assert "tried Protocol 2 at 1000000 bit/s" in err and "--robot" in err, err
    assert "aer scan --all-bauds" in err
    assert main(["servo", "get", "--port", port, "--id", "1", "present_temperature",
                 "--robot", str(robot)]) == 0
    assert "present_temperature @ 146: 25" in capsys.readouterr().out


# --- perform: the set-up's summary line, --json; telemetry's clamps ---------------------

def test_perform_setup_is_one_line_and_clamps_are_broken_down(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a tension far above what the servos' P gain reaches: the gain register clamps
    robot, scene = write_rig(tmp_path / "rig", tension_nm=400.0)
    log = tmp_path / "run.tel"
    base = ["perform", str(scene), "--robot", str(robot), "--lockstep", "--soft-start",
            "0.3", "--soft-stop", "0.2", "--force"]
    with emulated_port(robot) as port:
        assert main([*base, "--port", port, "-o", str(log)]) == 0
        out = capsys.readouterr().out
        setup = [line for line in out.splitlines() if line.startswith("setup:")]
        assert len(setup) == 1, setup
        assert "changed on 3 servos" in setup[0] and "-v lists them" in setup[0]
        assert f"wrote {log}" in out
    with emulated_port(robot) as port:  # a fresh bus: its registers are set up again
        assert main([*base, "--port", port, "-v", "--json"]) == 0
        cap = capsys.readouterr()
        summary = json.loads(cap.out)  # standard output is the JSON alone
        assert summary["plan_cycles"] == 151 and summary["exit_code"] == 0
        verbose = [line for line in cap.err.splitlines() if line.startswith("setup: ID ")]
        assert len(verbose) >= 3 and int(setup[0].split()[1]) == len(verbose)
    assert main(["telemetry", str(log)]) == 0
    out = capsys.readouterr().out
    assert "clamped cycles " in out and " of " in out.split("clamped cycles ")[1]
    assert "gain high" in out, out
    assert main(["telemetry", str(log), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["clamps"] and set(s["clamps"]) <= {"j0", "j1", "j2"}
    assert all(0 < n <= s["records"] for reasons in s["clamps"].values()
               for n in reasons.values())
    assert max(n for reasons in s["clamps"].values() for n in reasons.values()) <= \
        s["clamped_cycles"]


def test_setup_summary_counts_each_kind() -> None:
    from aer_robot.hardware.commands.perform import SetupLines

    lines: list[str] = []
    log = SetupLines(lines.append)
    for sid in (1, 2):
        log(f"setup: ID {sid}: return delay 0")
        log(f"setup: ID {sid}: min position limit {1000 + sid}")
    log("latency ok")
    assert lines == ["setup: 4 registers changed on 2 servos (return delay x2, min position "
                     "limit x2); -v lists them", "latency ok"]


# --- servo mode's table -----------------------------------------------------------------

def test_servo_mode_prints_the_check_table(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["rehearse", "wave", "--robot", "aer_torso", "--mode", "servo"])
    out = capsys.readouterr().out
    assert code in (0, 1)
    assert out.startswith("rehearsal of plan ") and "(servo" in out
    marks = [line.strip()[:6] for line in out.splitlines() if line.strip().startswith("[")]
    assert len(marks) >= 6 and set(marks) <= {"[ok  ]", "[warn]", "[FAIL]"}, out
    assert "{" not in out and "tracking_rms_rad" not in out  # no dictionaries of floats


# --- a take's numbers -------------------------------------------------------------------

def test_take_numbers_have_no_float_noise(tmp_path: Path) -> None:
    from aer_robot.live.controls import PlannerOptions, number_text
    from aer_robot.live.takes import TakeRecord, write_take

    assert number_text(77.60000000000001) == "77.6"
    assert number_text(0.1 + 0.2) == "0.3"
    assert float(number_text(1 / 3)) == pytest.approx(1 / 3, rel=1e-12)
    assert number_text(1e-20) == "1e-20" and number_text(-2.0) == "-2.0"
    rec = TakeRecord(robot="aer_humanoid", entries=[("a1", "wave", 77.60000000000001, "main")],
                     edit_lines=[f"SetDuration {{a1}} REL {number_text(0.7 * 3)}"],
                     actions_text="", sketches=[], base_edits=[], action_paths=[],
                     options=PlannerOptions(), end_s=80.0)
    scene = write_take(rec, tmp_path).read_text()
    assert "  77.6 wave as a1" in scene and "77.60000000000001" not in scene
    assert (tmp_path / "take.edits").read_text() == "SetDuration {a1} REL 2.1\n"


def test_live_doc_does_not_contradict_itself(repo: Path) -> None:
    text = (repo / "docs" / "live.md").read_text()
    assert "## Gamepad" in text
    assert "not implemented" not in text.lower(), "the gamepad is implemented (## Gamepad)"
