"""``aer explore SCENE`` and ``aer explore choose DIR VARIANT`` (thesis 1.2, 9.3).

``explore`` rehearses the product of the variants in parallel (:mod:`aer_robot.sim.explore.runner`),
writes ``results.csv`` as they finish, then the contact grid and ``index.html``; Ctrl-C
keeps the finished rows (and writes the gallery of them). ``choose`` writes a variant's
edits file, which re-plans to the variant's plan. Exit codes: 0 every variant was
rehearsed (validated or not: the table says), 1 some variant failed, 2 bad input,
130 interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from aer_robot.cli.common import (
    EXIT_CHECK,
    EXIT_OK,
    FORMATTER,
    SubParsers,
    add_out,
    is_stdout,
    say,
    wrote,
)
from aer_robot.errors import InputError, SourceLocation
from aer_robot.stop_signals import StopSignals

if TYPE_CHECKING:
    from aer_robot.sim.explore.variants import Variant

EPILOG = """examples:
  aer explore greeting --sketch none --sketch old_man \\
      --vary 'SetTension {* * * r_shoulder_*} ABS [50, 150, 400]' -o explore/
  aer explore wave --edits a.edits --edits b.edits --mode kinematic --workers 2 -o ex/
  aer explore wave --sketch old_man --sketch energetic --cluster 10.0.0.5:6379 -o ex/
  aer explore choose explore/ v04 -o chosen.edits

The variants are the product of the --sketch choices (none: no sketch), the --edits
choices (none: no edits file) and the values of each --vary line. Open DIR/index.html to
compare them; results.csv has one row per variant, written as each finishes.
"""


def register(sub: SubParsers) -> None:
    """Add ``explore`` to ``aer``."""
    p = sub.add_parser(
        "explore", help="a grid of variants of a scene, rehearsed in parallel, to compare "
        "and choose from", formatter_class=FORMATTER, epilog=EPILOG,
        usage="aer explore SCENE [options] -o DIR\n       aer explore choose DIR VARIANT "
              "[-o OUT.edits]")
    p.add_argument("scene", help="scene file or shipped scene name (or 'choose')")
    p.add_argument("choose_args", nargs="*", metavar="DIR VARIANT",
                   help="after 'choose': the --out folder of a run and a variant id")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME|none",
                   help="a choice of the sketch axis (repeatable; none: no sketch)")
    p.add_argument("--edits", action="append", default=[], metavar="FILE|none",
                   help="a choice of the edits axis (repeatable; none: no edits file)")
    p.add_argument("--vary", action="append", default=[], metavar="'LINE'",
                   help="an edit line with one [v1, v2, ...] list: one axis (repeatable)")
    p.add_argument("--robot", default=None, metavar="NAME_OR_TOML",
                   help="robot name (aer list robots) or config TOML (default: the scene's)")
    p.add_argument("--mode", choices=("dynamic", "kinematic"), default="dynamic",
                   help="rehearsal mode of every variant (as aer rehearse)")
    p.add_argument("--ground", choices=("floor", "sticky"), default="floor",
                   help="ground of every variant (as aer rehearse)")
    p.add_argument("--actuator", choices=("antagonistic", "pd"), default="antagonistic",
                   help="actuator of every variant (as aer rehearse)")
    p.add_argument("--no-balance", action="store_true",
                   help="dynamic mode: no balance controller")
    p.add_argument("--end", type=float, default=None, metavar="S",
                   help="rehearse each variant up to S seconds only (a quick look)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: the cores; with --cluster: its CPUs)")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run on the Ray cluster whose head is at ADDRESS (HOST:PORT, or "
                        "auto); pip install \"aer-robot[cluster]\"")
    add_out(p, "the exploration's folder (results.csv, variants, gallery; required); "
            "after 'choose': the edits file to write (default ./VARIANT.edits)",
            metavar="PATH", stdout=True)
    p.add_argument("--no-video", action="store_true", help="no video per variant")
    p.add_argument("--no-report", action="store_true",
                   help="no report folder per variant (plots, contact sheet, report.html)")
    p.add_argument("--no-grid", action="store_true", help="no contact grid")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_explore)


def cmd_explore(args: argparse.Namespace) -> int:
    if args.scene == "choose":
        return cmd_choose(args)
    if args.choose_args:
        raise InputError(SourceLocation("aer explore"), f"an extra argument "
                         f"{args.choose_args[0]!r}", "one SCENE (or: choose DIR VARIANT)")
    if args.out is None:
        raise InputError(SourceLocation("--out"), "no -o/--out DIR", "the folder to write to")
    if is_stdout(args.out):
        raise InputError(SourceLocation("--out"), "'-' (standard output)",
                         "a folder: an exploration writes files ('-o -' is for choose)")
    args.out = Path(args.out)
    if args.workers is not None and args.workers < 1:
        raise InputError(SourceLocation("--workers"), str(args.workers), "a number >= 1")
    if args.end is not None and not args.end > 0:
        raise InputError(SourceLocation("--end"), str(args.end), "a time > 0 (s)")
    from aer_robot.scene import find_scene, load_scene
    from aer_robot.sim.explore.variants import variants

    scene = args.scene
    if Path(scene).is_file():  # the workers' folder may differ
        scene = str(Path(scene).resolve())
    find_scene(scene)
    load_scene(scene, robot=args.robot)  # a bad scene is bad input, before any variant
    grid = variants(scene, args.sketch, args.edits, args.vary)
    if args.cluster:
        from aer_robot.sim.explore.runner import check_cluster

        check_cluster(args.cluster)
    return explore(grid, args, scene)


def explore(grid: Sequence[Variant], args: argparse.Namespace, scene: str) -> int:
    """Run the grid, writing results.csv as variants finish, then the grid and gallery."""
    from aer_robot.sim.explore.gallery import write_contact_grid, write_index
    from aer_robot.sim.explore.results import RESULTS, ResultsWriter, read_rows
    from aer_robot.sim.explore.runner import default_workers, run_local, run_ray
    from aer_robot.sim.explore.worker import Settings, VariantResult

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    settings = Settings(
        scene=scene, out_dir=str(out), robot=args.robot, mode=args.mode, ground=args.ground,
        actuator=args.actuator, balance=not args.no_balance, end_s=args.end,
        report=not args.no_report, video=not args.no_video, grid=not args.no_grid)
    n_vary = len(args.vary)
    writer = ResultsWriter(out / RESULTS, n_vary)
    command = "aer explore " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if (
        len(sys.argv) > 1 and sys.argv[1] == "explore") else f"aer explore {args.scene}"
    where = (f"the Ray cluster at {args.cluster}" if args.cluster else
             f"{min(args.workers or default_workers(), len(grid))} worker processes")
    say(f"exploring {len(grid)} variants of {args.scene} on {where} -> {out}/{RESULTS}")
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(grid), unit="variant", desc="explore", file=sys.stderr)
    t0 = time.monotonic()

    def on_result(variant: Variant, result: VariantResult) -> None:
        vdir = out / "variants" / variant.id
        for name, data in result.files.items():
            path = vdir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        cells = writer.add({**result.row, "folder": f"variants/{variant.id}"})
        line = (f"[{len(writer.rows)}/{len(grid)}] {variant.id} {variant.describe()}: "
                + (("validated" if cells["validated"] == "yes" else
                    f"not validated ({cells['worst_check']})") if cells["status"] == "ok"
                   else f"FAILED {cells['error']}"))
        if bar is not None:
            bar.write(line)
            bar.update(1)
        else:
            say(line)

    finished = interrupted = False
    try:
        with StopSignals():
            if args.cluster:
                run_ray(grid, settings, args.cluster, args.workers, on_result)
            else:
                run_local(grid, settings, args.workers or default_workers(), on_result)
        finished = True
    except KeyboardInterrupt:  # Ctrl-C, or a terminating signal (StopSignals)
        interrupted = True
        raise
    finally:
        if bar is not None:
            bar.close()
        writer.close()
        # the file is the record: a Ctrl-C between a row's write and its bookkeeping must
        # not leave the gallery one row short of results.csv
        rows = sorted(read_rows(out), key=lambda r: r["variant"])
        if interrupted:
            say(f"interrupted: {len(rows)} of {len(grid)} variants finished; "
                f"{out / RESULTS} has them", err=True)
        if not args.no_grid and finished:
            write_contact_grid(out, rows)
        index = write_index(out, rows, scene=args.scene, command=command, finished=finished)
    n_failed = sum(r["status"] != "ok" for r in rows)
    n_ok = sum(r["validated"] == "yes" for r in rows)
    say(f"{len(rows)} variants in {time.monotonic() - t0:.1f} s: {n_ok} validated, "
        f"{len(rows) - n_ok - n_failed} not validated, {n_failed} failed")
    say(f"results: {out / RESULTS}\ngallery: {index}")
    return EXIT_CHECK if n_failed else EXIT_OK


def cmd_choose(args: argparse.Namespace) -> int:
    """``aer explore choose DIR VARIANT [-o OUT.edits]``."""
    from aer_robot.sim.explore.results import read_rows

    if len(args.choose_args) != 2:
        raise InputError(SourceLocation("aer explore choose"),
                         f"{len(args.choose_args)} arguments", "DIR VARIANT")
    folder, vid = Path(args.choose_args[0]), args.choose_args[1]
    rows = read_rows(folder)
    ids = [r["variant"] for r in rows]
    if vid not in ids:
        from aer_robot.errors import did_you_mean

        raise InputError(SourceLocation(str(folder / "results.csv")), f"no variant {vid!r}",
                         f"one of {ids}", suggestion=did_you_mean(vid, ids))
    src = folder / "variants" / vid / f"{vid}.edits"
    if not src.is_file():
        raise InputError(SourceLocation(str(src)), "no such file",
                         f"the edits file aer explore wrote for {vid}")
    row = rows[ids.index(vid)]
    what = (f"(variant {vid}: sketch {row['sketch']}, edits {row['edits']}"
            + (f", {row['vary']}" if row.get("vary") else "") + ")")
    header = src.read_text(encoding="utf-8").splitlines()[1].removeprefix("# re-plan: ")
    if is_stdout(args.out):  # the edits text alone on standard output, the rest on stderr
        sys.stdout.buffer.write(src.read_bytes())
        sys.stdout.flush()
        say(f"wrote standard output {what}", err=True)
        say("re-plan: " + header.replace(f"--edits {vid}.edits", "--edits FILE"), err=True)
        return EXIT_OK
    dst = Path(args.out) if args.out else Path(f"{vid}.edits")
    dst.write_bytes(src.read_bytes())
    wrote(f"{dst} {what}")
    say("re-plan: " + header.replace(f"--edits {vid}.edits", f"--edits {dst}"))
    if dst.name != src.name:
        say(f"note: the plan names its edits file, so it records edits:{dst.name} where the "
            f"variant's says edits:{src.name}; everything else is the same")
    return EXIT_OK


__all__ = ["cmd_choose", "cmd_explore", "register"]
