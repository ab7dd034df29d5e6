"""The core's commands: ``aer plan``, ``aer sample``, ``aer explain`` (thesis 7.2-7.4).

``plan`` runs the MPI on a scene with its sketches and edits into a BRep (aer-brep/1 JSON),
``sample`` reads a plan's joint angles at a rate, ``explain`` shows which properties set a
joint's transition elements (the provenance of the MPI's merge, 7.4).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.brep import BRep, TransitionElement
from aer_robot.cli.common import (
    EXIT_OK,
    FORMATTER,
    SubParsers,
    add_out,
    add_plan_inputs,
    is_stdout,
    suggest,
    write_text_out,
)
from aer_robot.errors import InputError, SourceLocation
from aer_robot.planning import load_plan, plan_scene

#: ``aer sample`` bounds: the rate and the rows of one CSV (docs/formats.md, Limits)
MAX_SAMPLE_RATE_HZ = 10_000.0
MAX_SAMPLE_ROWS = 10_000_000


def register(sub: SubParsers) -> None:
    """Add ``plan``, ``sample`` and ``explain`` to ``aer``."""
    p = sub.add_parser("plan", help="plan a scene into a BRep (aer-brep/1 JSON)",
                       formatter_class=FORMATTER,
                       epilog="example:\n  aer plan greeting --sketch old_man -o plan.json")
    add_plan_inputs(p)
    add_out(p, "plan JSON to write", required=True, old=("--output",), metavar="PLAN.json",
            stdout=True)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--no-shape-solver", action="store_true",
                   help="plan without the body shape solver (postures and reach not solved)")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("sample", help="sample a plan into a CSV trajectory",
                       formatter_class=FORMATTER,
                       epilog="example:\n  aer sample plan.json --rate 100 -o traj.csv")
    p.add_argument("plan", type=Path, help="a plan JSON (aer plan)")
    p.add_argument("--rate", type=float, required=True, metavar="HZ",
                   help=f"samples per second, at most {MAX_SAMPLE_RATE_HZ:g}")
    add_out(p, "CSV: t, then one column per DOF in radians", required=True,
            old=("--output",), metavar="TRAJ.csv", stdout=True)
    p.add_argument("--signals", action="store_true", help="also write the signal tracks")
    p.set_defaults(func=cmd_sample)

    p = sub.add_parser("explain", help="why a joint does what it does at a time",
                       formatter_class=FORMATTER,
                       epilog="example:\n  aer explain plan.json --dof l_elbow_pitch --at 3.2")
    p.add_argument("plan", type=Path, help="a plan JSON (aer plan)")
    p.add_argument("--dof", required=True, help="DOF or signal name")
    p.add_argument("--at", type=float, default=None, metavar="SECONDS",
                   help="time to explain (default: every element of the track)")
    p.add_argument("--json", action="store_true", help="the elements and provenance as JSON")
    p.set_defaults(func=cmd_explain)


def cmd_plan(args: argparse.Namespace) -> int:
    brep = plan_scene(args.scene, args.sketch, args.edits, args.robot,
                      shape_solver=not args.no_shape_solver, allow_missing=args.allow_missing)
    where = write_text_out(args.out, brep.dumps())
    # with -o - the plan is standard output: the summary goes to standard error
    to = sys.stderr if is_stdout(args.out) else sys.stdout
    n = sum(len(t) for t in brep.tracks.values())
    summary = {"plan": where, "robot": brep.skeleton.robot,
               "duration_s": brep.duration_s, "elements": n, "plan_hash": brep.plan_hash(),
               "warnings": brep.warnings}
    if args.json:
        print(json.dumps(summary, indent=1), file=to)
    else:
        print(f"planned {args.scene} on {brep.skeleton.robot}: {brep.duration_s:.2f} s, "
              f"{n} transition elements -> {where}", file=to)
        for w in brep.warnings:
            print(f"warning: {w}", file=to)
    return EXIT_OK


def cmd_sample(args: argparse.Namespace) -> int:
    if not 0.0 < args.rate <= MAX_SAMPLE_RATE_HZ:  # also refuses nan
        raise InputError(SourceLocation("--rate"), f"--rate {args.rate:g}",
                         f"a rate in (0, {MAX_SAMPLE_RATE_HZ:g}] Hz")
    brep = load_plan(args.plan)
    rows = brep.duration_s * args.rate
    if rows > MAX_SAMPLE_ROWS:
        raise InputError(SourceLocation("--rate"), f"{rows:.0f} samples ({brep.duration_s:g} s "
                         f"at {args.rate:g} Hz)", f"at most {MAX_SAMPLE_ROWS} rows: a lower "
                         "--rate")
    s = brep.sample_rate(args.rate)
    n = len(brep.skeleton.track_names) if args.signals else s.n_dofs
    cols = ["t", *s.tracks[:n]]
    data = np.column_stack([s.times_s, s.value[:, :n]])
    text = io.StringIO()
    text.write(",".join(cols) + "\n")
    np.savetxt(text, data, delimiter=",", fmt="%.9g")
    where = write_text_out(args.out, text.getvalue())
    print(f"{len(s.times_s)} samples x {n} tracks at {args.rate:g} Hz -> {where}",
          file=sys.stderr if is_stdout(args.out) else sys.stdout)
    return EXIT_OK


def _explain_element(brep: BRep, e: TransitionElement) -> dict[str, Any]:
    return {
        "label": str(e.label), "start_s": e.start_s, "duration_s": e.duration_s,
        "hold_s": e.hold_s, "end_s": e.end_s, "start_value": brep.start_value(e),
        "value": e.value, "curve": list(e.curve.as_tuple()),
        "tension": [e.start_tension, e.end_tension], "damping": [e.start_damping,
                                                                   e.end_damping],
        "base": {"start_s": e.tags.get("base_start_s"), "duration_s": e.base_duration_s,
                 "hold_s": e.base_hold_s},
        "provenance": {k: [p.to_json() for p in v] for k, v in e.provenance.items()},
    }


def cmd_explain(args: argparse.Namespace) -> int:
    if args.at is not None and not math.isfinite(args.at):
        raise InputError(SourceLocation("--at"), f"--at {args.at}", "a time in seconds")
    brep = load_plan(args.plan)
    if args.dof not in brep.tracks:
        raise InputError(SourceLocation("--dof"), f"track {args.dof!r}",
                         f"a DOF or signal of {brep.skeleton.robot}",
                         suggestion=suggest(args.dof, brep.tracks))
    track = brep.tracks[args.dof]
    if args.at is None:
        chosen = list(track)
    else:
        active = [e for e in track if e.start_s <= args.at < e.end_s]
        before = [e for e in track if e.end_s <= args.at]
        chosen = active or before[-1:]
    out = [_explain_element(brep, e) for e in chosen]
    if args.json:
        print(json.dumps(out, indent=1))
        return EXIT_OK
    if not out:
        print(f"{args.dof}: no element acts at {args.at} s; it rests at "
              f"{brep.skeleton.rest_value(args.dof):.3f}")
        return EXIT_OK
    for d in out:
        at = args.at
        phase = ""
        if at is not None:
            if at < d["start_s"] + d["duration_s"]:
                phase = " (moving)"
            elif at < d["end_s"]:
                phase = " (holding)"
            else:
                phase = " (finished; the track holds its value)"
        print(f"{args.dof} {d['label']}{phase}")
        print(f"  moves {d['start_value']:.3f} -> "
              f"{'stays' if d['value'] is None else format(d['value'], '.3f')} from "
              f"{d['start_s']:.3f} s for {d['duration_s']:.3f} s, holds {d['hold_s']:.3f} s")
        b = d["base"]
        if b["start_s"] is not None:
            print(f"  base layout: start {b['start_s']:.3f} s, duration {b['duration_s']:.3f} s,"
                  f" hold {b['hold_s']:.3f} s")
        for attr, provs in sorted(d["provenance"].items()):
            print(f"  {attr}:")
            for prop, channel, level, params in provs:
                print(f"    {prop:<22} {channel:<24} {level:<22} {params}")
    return EXIT_OK
