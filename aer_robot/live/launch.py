"""Starting a live session (thesis 10.2.6): the options of ``aer live`` and the
:class:`~aer_robot.live.planner.LivePlanner` built from a scene or an action library (its
robot, actions, sketches, edits and world objects).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from aer_robot.live.planner import LivePlanner
from aer_robot.mpi import ShapeSolver

# ---------------------------------------------------------------------------------------
# Entry point and command line
# ---------------------------------------------------------------------------------------

DESCRIPTION = """Puppeteer a robot live: trigger actions and play tension, tempo, extent,
amplitude, gaze and balance while the plan is extended and streamed (thesis 10.2.6).
Inputs: the keyboard in this terminal (always), MIDI (--midi PORT, or --midi-virtual NAME
to open a virtual port) and OSC over UDP (--osc PORT). OSC listens on 127.0.0.1 only
unless --osc-host says otherwise, which needs --allow-remote and a shared --token that
every message must carry as its first argument. The mapping file (default:
configs/live/default.toml) says which key, note, controller or address drives what.
The take is written as SCENE + EDITS (+ ACT) to --record DIR; `aer plan DIR/take.scene`
re-plans it to the same motion."""


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``aer live`` (the lead wires the command in aer_robot/cli.py)."""
    p.add_argument("scene", help="a scene (its actions, sketches and edits are used; its "
                   "script is not played) or an action file/directory to puppeteer")
    p.add_argument("--robot", default=None, help="robot name or config TOML")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--port", default=None, metavar="DEVICE",
                     help="stream to the servos on this serial port (hardware streamer)")
    out.add_argument("--sim", action="store_true",
                     help="drive the MuJoCo plant in real time (the default output)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable; aer list sketches; default: "
                        "the scene's)")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="animator edits file to layer (repeatable; default: the scene's)")
    p.add_argument("--mapping", type=Path, default=None, metavar="TOML",
                   help="input mapping (default configs/live/default.toml)")
    p.add_argument("--midi", default=None, metavar="PORT", help="MIDI input port to open")
    p.add_argument("--midi-virtual", default=None, metavar="NAME",
                   help="open a virtual MIDI input port called NAME (ALSA)")
    p.add_argument("--osc", type=int, default=None, metavar="PORT",
                   help="listen for OSC on UDP PORT (127.0.0.1 unless --osc-host)")
    p.add_argument("--osc-host", default="127.0.0.1", metavar="ADDR",
                   help="address to listen on; anything but loopback needs --allow-remote "
                        "and --token")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow listening beyond this machine (with --token)")
    p.add_argument("--token", default=None,
                   help="shared token: OSC messages must carry it as their first argument")
    p.add_argument("--no-keyboard", action="store_true", help="do not read the terminal")
    p.add_argument("--gamepad", nargs="?", const="auto", default="auto", metavar="DEVICE",
                   help="a gamepad (Linux joystick API); default: the first /dev/input/js* "
                        "when one is present")
    p.add_argument("--no-gamepad", action="store_true", help="ignore any gamepad")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate (default: the robot's bus control_rate_hz)")
    record = p.add_argument("-o", "--out", "--record", dest="record", type=Path,
                            default=Path("live-take"), metavar="DIR",
                            help="where the take is written when the session ends (default "
                                 "./live-take); formerly --record, still accepted until the "
                                 "next release")
    # aer's help (aer_robot.cli.common.Formatter) leaves the old name out of the listing
    record.aer_hidden_aliases = ("--record",)  # type: ignore[attr-defined]
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="end the session after S seconds")
    p.add_argument("--watchdog", type=float, default=0.1, metavar="S",
                   help="--port: the servos' bus watchdog (default 0.1 s; at most 2.54): a "
                        "servo that hears nothing for S stops where it is")
    p.add_argument("--reply-timeout", type=float, default=None, metavar="S",
                   help="--port: how long past its wire time a servo's reply may come "
                        "(default the SDK's 34 ms)")
    p.add_argument("--lockstep", action="store_true",
                   help="--port: step the session as fast as the bus answers (an emulated "
                        "bus in lockstep, `aer bus serve`), not on the wall clock")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (steps, late and skipped rows, watchdog "
                        "trips, every input's counters, the exit code)")
    p.add_argument("--no-shape-solver", action="store_true",
                   help="plan without the body shape solver (shape sets, postures and the "
                        "intensity control then do nothing; re-plan the take with aer plan "
                        "--no-shape-solver)")


@dataclass
class LiveSetup:
    """What :func:`build_planner` makes from a scene or action library."""

    planner: LivePlanner
    rate_hz: float
    lookahead_steps: int


def build_planner(source: str, *, robot: str | None = None, sketches: Sequence[str] = (),
                  edits: Sequence[str] = (), mapping: Path | None = None,
                  solver: ShapeSolver | None = None, warm: bool = True,
                  presolve: bool = True) -> LiveSetup:
    """A LivePlanner for a scene (its robot, actions, sketches, edits and world objects) or
    for an action file or directory (the shipped robot unless ``robot``). ``solver``: the
    body shape solver to plug into planning (``aer live`` passes ``aer_robot.sim.shape``'s);
    ``warm``: solve the shape-set actions ahead at start, ``presolve``: again in a
    separate process after each intensity change (:class:`LivePlanner`)."""
    from aer_robot.formats.scene import read_scene
    from aer_robot.live.input_map import load_mapping
    from aer_robot.robot_config import load_robot_config
    from aer_robot.scene import (
        find_scene,
        load_action_library,
        load_edits,
        load_sketch,
        shipped_registry,
    )
    from aer_robot.skeleton import DEFAULT_ROBOT

    registry = shipped_registry()
    m = load_mapping(mapping)
    src = Path(source)
    action_paths: list[Path] = []
    sketch_names = list(sketches)
    edit_paths = list(edits)
    robot_name = robot
    world: dict[str, tuple[float, float, float]] = {}
    if src.suffix == ".act" or src.is_dir():
        action_paths = [src]
    else:
        scene_path = find_scene(source)
        node = read_scene(scene_path)
        action_paths = [scene_path.parent / t.text for t in node.action_paths]
        sketch_names = [t.text for t in node.sketches] + sketch_names
        edit_paths = [str(scene_path.parent / t.text) for t in node.edits] + edit_paths
        robot_name = robot or (node.robot.text if node.robot else None)
        world = {o.name: o.position_m for o in node.objects}
    config = load_robot_config(robot_name or DEFAULT_ROBOT)  # read once
    sk = config.skeleton
    lib = load_action_library(action_paths, sk, registry)
    sk_atts = [load_sketch(s, sk, registry) for s in sketch_names]
    ed_atts = [load_edits(e, sk, registry, (Path.cwd(),)) for e in edit_paths]
    planner = LivePlanner(sk, lib.actions, registry=registry, sketches=sk_atts, edits=ed_atts,
                          options=m.options, sketch_names=sketch_names, edit_paths=edit_paths,
                          action_paths=[str(p) for p in action_paths], solver=solver,
                          world=world, warm=warm, presolve=presolve)
    bus = config.bus_table
    rate = float(bus.get("control_rate_hz", 100.0) if isinstance(bus, dict) else 100.0)
    return LiveSetup(planner, m.rate_hz or rate, m.lookahead_steps)
