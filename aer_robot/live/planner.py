"""The incremental planner: a BRep extended while it is performed (thesis 10.2.6).

"It is straightforward to extend the system to interactive applications ... The system
simply needs to plan one or two actions ahead of the current time." :class:`LivePlanner`
does that on top of :class:`~aer_robot.live.timeline.TakeTimeline`:

- **Commit horizon.** The session tells the planner up to which time commands have been
  streamed; nothing before it ever changes. A trigger takes effect at the first
  uncommitted control step. Triggered actions are planned at once by the real MPI (7.4)
  but spliced (cut, blended) only when the stream reaches their start, so actions queued
  one or two ahead can still be re-planned or dropped.
- **Controls** (7.3.3 properties written as edit lines of the take): tempo (SetDuration and
  SetHoldTime REL), extent (VaryExtent REL, 5.6.2), amplitude (VaryAmplitude REL, 5.6.1: an
  action-level property, so it applies from the next action), tension (SetTension ABS on the
  normalised very_loose..very_tense scale of 6.3.5/10.2.6, a 0..1 knob interpolated per
  joint), gaze (a head movement toward a yaw/pitch), balance offset (balance_x_m /
  balance_y_m signals) and the shape-set intensity (5.5: a 0..1 factor on the intensity
  ``i`` of every shape-set call reaching a pose, ``i -> k i``: 0 the neutral origin of the
  set, 1 the pose as authored; the calls are restated at ``k i`` as pose lines of the take,
  solved by the injected :class:`~aer_robot.mpi.ShapeSolver`). A change applies from the
  next transition: later poses of running actions get lines and are re-planned, queued
  actions are re-planned (intensity lazily: just before the pose it changes is streamed);
  tension and gaze change smoothly within the current transition (a tension split; a gaze
  movement that blends from the present head motion).
- **Idle**: with nothing triggered the character shifts its weight (the balance signal of
  GenerateWeightShifts, 7.3.3 and 9.3.4) with a small torso sway, one shift ahead.
- **hold** freezes softly (everything settles), **rest** returns to the rest pose, **stop**
  holds and ends the take.
- **Recording**: every spliced entry and every line is kept (lines append-only, so a line's
  merge order in the take's .edits file is the one it had live); :meth:`LivePlanner.take`
  returns the script and edits that :func:`~aer_robot.live.timeline.plan_take` re-plans to
  the same motion.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import pickle
import socket
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from aer_robot.actions import ActionDesc, ScriptEntry
from aer_robot.brep import BRep
from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.properties import parse_property_lines
from aer_robot.labels import Label, parse_pattern
from aer_robot.live import splice
from aer_robot.live.timeline import (
    GAZE,
    HOLD,
    IDLE,
    REST,
    STOP,
    TENSION,
    BlendOptions,
    Instance,
    Planned,
    TakeTimeline,
    alias_for,
    tension_values,
)
from aer_robot.mpi import Attachment, Planner, ShapeRequest, ShapeSolver
from aer_robot.properties.base import Category, Channel, Level, Origin, Property, Registry, bind
from aer_robot.properties.composite import CompositeProperty
from aer_robot.skeleton import TENSION_LEVELS, Skeleton

CONTROLS: Final = ("tempo", "extent", "amplitude", "tension", "intensity", "balance_x",
                   "balance_y")
#: neutral values: no edit line is written for them (intensity 1: shape sets as authored)
NEUTRAL: Final[dict[str, float]] = {"tempo": 1.0, "extent": 1.0, "amplitude": 1.0,
                                    "intensity": 1.0, "balance_x": 0.0, "balance_y": 0.0}
#: controls whose range the planner itself enforces (a mapping's [controls] may narrow it)
LIMITS: Final[dict[str, tuple[float, float]]] = {"intensity": (0.0, 1.0)}
#: shape data the live intensity does not restate (they do not set the pose's shape keys in
#: order: the default posture blends by Table 5.5, the balance offset merges on its own)
_NOT_RESTATED: Final = ("SetCharShapeParam", "AdjustBalance")
LEVELS: Final = tuple(TENSION_LEVELS)
Mode = Literal["cut", "queue"]


def tension_at(skeleton: Skeleton, dof: str, knob: float) -> float:
    """The tension (N.m/rad) of a 0..1 knob on the joint's normalised scale (6.3.5):
    0 = very_loose, 0.25 = loose, 0.5 = medium, 0.75 = tense, 1 = very_tense; linear in
    between on the joint's own (calibrated) levels."""
    k = min(max(knob, 0.0), 1.0) * (len(LEVELS) - 1)
    i = min(math.floor(k), len(LEVELS) - 2)
    f = k - i
    lo = skeleton.tension_level(dof, LEVELS[i])
    hi = skeleton.tension_level(dof, LEVELS[i + 1])
    return lo + (hi - lo) * f


def _num(x: float) -> str:
    """Shortest round-trip text of a float, as the formats read numbers (no nan/inf)."""
    if not math.isfinite(x):
        raise ValueError(f"not a finite number: {x}")
    text = repr(float(x))
    return text


def _word(v: object) -> str:
    """A low-level shape value as a posture line writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return _num(float(v))
    return str(v)


def restate_shape_line(prop: Property, pattern: str, factor: float) -> str:
    """One line restating a pose's shape data (5.5) with every shape-set intensity times
    ``factor``: a shape-set call (SetReach / SetPosture, CreateRecoil's SetPosture) as the
    same call at ``factor * i`` (target, frame, arm, perturbation and anticipation kept), a
    low-level SetPosture (keys or a posture file) as its ``KEY VALUE`` pairs."""
    vals = prop.values
    if "call" in vals:
        c = vals["call"]
        name = "SetReach" if prop.name == "SetReach" else "SetPosture"
        parts = [name, "{" + pattern + "}", str(c.shape_set)]
        if c.target_object:
            parts.append(str(c.target_object))
        elif c.target is not None:
            parts += [_num(float(x)) for x in c.target]
        parts.append(_num(float(c.intensity) * factor))
        if c.frame != "thesis":
            parts.append(f"frame={c.frame}")
        if c.arm:
            parts.append(f"arm={c.arm}")
        if c.vary:
            parts.append(f"vary={_num(float(c.vary))}")
        if c.seed:
            parts.append(f"seed={int(c.seed)}")
        if c.anticipate:
            parts.append(f"anticipate={_num(float(c.anticipate))}")
        return " ".join(parts)
    params = vals.get("params", {})
    pairs = " ".join(f"{k} {_word(v)}" for k, v in params.items())
    return f"SetPosture {{{pattern}}} {pairs}"


def _is_shape_data(p: Property) -> bool:
    return p.category is Category.SHAPE_SOLVER or isinstance(p, CompositeProperty)


def _has_shape_call(p: Property) -> bool:
    """A shape-set call, or a composite that may expand into one (CreateRecoil)."""
    return "call" in p.values or isinstance(p, CompositeProperty)


def _desc_props(desc: ActionDesc) -> list[Property]:
    out = list(desc.properties)
    for c in desc.cycles:
        out.extend(c.properties)
        for pose in c.poses:
            out.extend(pose.properties)
            out.extend(pose.calc)
            for d in pose.dofs:
                out.extend(d.properties)
    return out


@dataclass(frozen=True)
class ShapePose:
    """A pose's authored shape data as M2 gathered it (the take's own lines left out):
    ``restate`` the sources from its first shape-set call on that set shape keys in merge
    order; ``pose_level`` whether any of its shape data is the pose's own (then the solver
    writes the whole body, 5.5.3, and the restated lines address the pose, else its cycle);
    ``last_key`` the latest merge key among them (the restated lines must sort after it)."""

    cycle: int
    pose: int
    rep: int
    restate: tuple[Property, ...]
    pose_level: bool
    last_key: tuple[int, int, int]


class RequestCapture:
    """A stand-in shape solver that keeps M2's requests and solves nothing: planning an
    action with it costs a fraction of a millisecond, so the control loop itself gathers
    the poses a changed intensity needs (what the MPI would hand the real solver) and the
    solve-ahead process solves them (:class:`SolveAhead`)."""

    def __init__(self) -> None:
        self.requests: list[ShapeRequest] = []

    def solve_pose(self, request: ShapeRequest) -> dict[str, float]:
        self.requests.append(request)
        return {}

    def take_warnings(self) -> list[str]:
        return []


#: jobs sent but not yet read by the solve-ahead process, at most (more wait in the planner,
#: so a send never blocks: what is in flight fits the socket's buffer many times over)
_MAX_IN_FLIGHT: Final = 8
#: the solve-ahead process runs at this niceness: on a loaded machine the control loop wins
_AHEAD_NICE: Final = 5
_AHEAD_MAIN: Final = ("import sys; from aer_robot.live.planner import _solve_ahead_main; "
                      "_solve_ahead_main(int(sys.argv[1]))")


class _Pickler(pickle.Pickler):
    """Requests name the skeleton the solve-ahead process already has (sent once)."""

    def __init__(self, file: io.BytesIO, skeleton: Skeleton) -> None:
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.skeleton = skeleton

    def persistent_id(self, obj: object) -> str | None:
        return "skeleton" if obj is self.skeleton else None


class _Unpickler(pickle.Unpickler):
    def __init__(self, data: bytes, skeleton: object) -> None:
        super().__init__(io.BytesIO(data))
        self.skeleton = skeleton

    def persistent_load(self, pid: object) -> object:
        if pid != "skeleton":
            raise pickle.UnpicklingError(f"unknown reference {pid!r}")
        return self.skeleton


def _solve_ahead_main(fd: int) -> None:
    """The solve-ahead process (started by :class:`SolveAhead`): a copy of the live
    planner's shape solver solving the requests it is sent, each solution sent back as soon
    as it is made. Between poses it reads every job waiting: a job of a newer generation (a
    newer intensity) replaces the work left, one of the same generation adds to it."""
    conn = Connection(fd)
    with contextlib.suppress(OSError):
        os.nice(_AHEAD_NICE)
    try:
        solver, skeleton = pickle.loads(conn.recv_bytes())
        conn.send(("ready", 0, None))
        gen, read = 0, 0
        work: list[Any] = []
        while True:
            n = 0
            while not work or conn.poll(0):  # block only when there is nothing to solve
                data = conn.recv_bytes()
                job = _Unpickler(data, skeleton).load()
                if job is None:
                    return
                g, requests = job
                n += 1
                if g != gen:
                    gen, work = g, list(requests)
                else:
                    work.extend(requests)
                if not work and not conn.poll(0):
                    break
            if n:
                read += n
                conn.send(("taken", read, None))
            if work:
                req = work.pop(0)
                try:
                    key, sol = solver.export_solution(req)
                    solver.take_warnings()
                    conn.send(("solution", key, sol))
                except Exception:  # solving ahead is an optimisation: never fatal
                    pass
            if not work:
                conn.send(("idle", read, None))
    except (EOFError, OSError, KeyboardInterrupt):
        return  # the live planner has gone
    except Exception as exc:
        with contextlib.suppress(Exception):
            conn.send(("error", 0, repr(exc)))


def _stop_ahead(proc: subprocess.Popen[bytes], conn: Connection) -> None:
    with contextlib.suppress(Exception):
        conn.send_bytes(pickle.dumps(None))
    deadline = time.monotonic() + 2.0
    while proc.poll() is None and time.monotonic() < deadline:
        with contextlib.suppress(Exception):  # drain: the process may be sending
            while conn.poll(0):
                conn.recv_bytes()
        time.sleep(0.01)
    if proc.poll() is None:
        proc.kill()
        proc.wait(2.0)
    conn.close()


class SolveAhead:
    """Solving shape-set poses ahead in a separate process with a copy of the shape solver
    (it must pickle and offer ``export_solution(request) -> (key, solution)`` and
    ``import_solution(key, solution)``, as ``sim.shape.BodyShapeSolver`` does).

    A process, not a thread: the solver and the MPI are mostly Python, so a solving thread
    holds the interpreter lock for whole switch intervals (5 ms) at a time and the control
    loop waits behind it at every call that releases the lock (measured: a control step's
    push 0.5 -> 7 ms, a trigger's handling before its plan 0.5 -> 12 ms, and a trigger waited
    for the shared solver while a solve ran). The process has its own solver, so nothing in
    the control loop ever waits for it: requests go out as small messages (never more than a
    few unread, so a send cannot block), solutions come back and are added to the live
    solver's cache (:meth:`pump`, non-blocking); a pose not solved yet is solved by the
    trigger itself. Started with ``sys.executable -c`` (not multiprocessing's spawn, which
    would re-run the main script of the program in the child)."""

    def __init__(self, solver: ShapeSolver, skeleton: Skeleton) -> None:
        imp = getattr(solver, "import_solution", None)
        if not (callable(getattr(solver, "export_solution", None)) and callable(imp)):
            raise TypeError(f"{type(solver).__name__} cannot solve ahead (it has no "
                            "export_solution/import_solution)")
        self._import: Callable[[str, object], None] = imp
        self.skeleton = skeleton
        blob = pickle.dumps((solver, skeleton), protocol=pickle.HIGHEST_PROTOCOL)
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)  # as it imports here
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", _AHEAD_MAIN, str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, env=env,
                start_new_session=True)  # Ctrl-C in the terminal is the planner's to handle
        finally:
            theirs.close()
        self._conn = Connection(mine.detach())
        # the solver (MBs) goes out while the process starts; jobs wait for its "ready"
        threading.Thread(target=self._send_quietly, args=(blob,), daemon=True,
                         name="aer-live-solve-ahead-init").start()
        self._stop = weakref.finalize(self, _stop_ahead, self._proc, self._conn)
        self.ready = False
        self.gen = 0
        self.sent = 0       # jobs sent
        self.taken = 0      # jobs the process has read
        self.idle_at = 0    # jobs read when the process last ran out of work
        self.held: list[bytes] = []  # jobs not sent yet (at most _MAX_IN_FLIGHT in flight)
        self.requests = 0   # poses submitted
        self.imported = 0   # solutions added to the live solver
        self.error: str | None = None

    def _send_quietly(self, blob: bytes) -> None:
        with contextlib.suppress(OSError):
            self._conn.send_bytes(blob)

    @property
    def alive(self) -> bool:
        return self.error is None and self._stop.alive and self._proc.poll() is None

    def new_generation(self) -> int:
        """A new intensity: jobs of older generations still waiting are dropped, and the
        process drops their work left when it reads the next job."""
        self.gen += 1
        self.held = []
        return self.gen

    def submit(self, requests: Sequence[ShapeRequest]) -> None:
        """Solve these poses too (after what this generation already asked)."""
        if not requests or not self.alive:
            return
        buf = io.BytesIO()
        _Pickler(buf, self.skeleton).dump((self.gen, list(requests)))
        self.held.append(buf.getvalue())
        self.requests += len(requests)
        self.pump()

    def pump(self) -> int:
        """Send what may go out and add the solutions that have arrived to the live solver
        (never blocks); returns how many solutions."""
        n = 0
        try:
            while self._conn.poll(0):
                n += self._take(self._conn.recv())
            while self.ready and self.held and self.sent - self.taken < _MAX_IN_FLIGHT:
                self._conn.send_bytes(self.held.pop(0))
                self.sent += 1
        except (EOFError, OSError) as exc:
            self.error = self.error or f"the solve-ahead process has gone ({exc!r})"
        return n

    def _take(self, msg: tuple[str, Any, Any]) -> int:
        kind, a, b = msg
        if kind == "solution":
            self._import(a, b)
            self.imported += 1
            return 1
        if kind == "ready":
            self.ready = True
        elif kind == "taken":
            self.taken = int(a)
        elif kind == "idle":
            self.idle_at = int(a)
        elif kind == "error":
            self.error = str(b)
        return 0

    @property
    def busy(self) -> bool:
        """Whether jobs are waiting, unread or being solved."""
        return bool(self.held) or self.idle_at < self.sent

    def wait(self, timeout_s: float = 120.0) -> bool:
        """Block until the process has started and every submitted job is solved and its
        solutions added (tests, benchmarks; the control loop never calls it). False on
        timeout or a dead process."""
        deadline = time.monotonic() + timeout_s
        self.pump()
        while self.busy or not self.ready:
            left = deadline - time.monotonic()
            if left <= 0 or not self.alive:
                return False
            self._conn.poll(min(left, 0.5))
            self.pump()
        return True

    def close(self) -> None:
        """End the process (idempotent)."""
        self._stop()


class ShapeCapture:
    """The injected shape solver (M2, 7.4.2), passing every request on and keeping the
    pose labels and shape data the MPI gathered, so that the live intensity restates exactly
    what the planner merged (no property semantics re-implemented here)."""

    def __init__(self, solver: ShapeSolver) -> None:
        self.solver = solver
        self.seen: list[tuple[Label, tuple[Property, ...]]] = []

    def solve_pose(self, request: ShapeRequest) -> dict[str, float]:
        self.seen.append((request.label, request.properties))
        return self.solver.solve_pose(request)

    def take_warnings(self) -> list[str]:
        return self.solver.take_warnings()


@dataclass(frozen=True)
class IdleOptions:
    enabled: bool = True
    signal: str = "balance_y_m"
    amplitude_m: float = 0.012
    period_s: float = 3.0
    sway_dof: str = "abdomen_roll"
    sway_rad: float = 0.03
    seed: int = 0


@dataclass(frozen=True)
class GazeOptions:
    yaw_dof: str = "neck_yaw"
    pitch_dof: str = "head_pitch"
    time_s: float = 0.4


@dataclass(frozen=True)
class PlannerOptions:
    """Everything the mapping file's [session], [idle], [gaze] and [rest] sections set."""

    queue_depth: int = 2
    blend: BlendOptions = field(default_factory=BlendOptions)
    idle: IdleOptions = field(default_factory=IdleOptions)
    gaze: GazeOptions = field(default_factory=GazeOptions)
    rest_time_s: float = 1.5
    tension_dofs: str = "@arms, @head, @torso"
    take_name: str = "take"


def generated_actions_text(skeleton: Skeleton, options: PlannerOptions) -> str:
    """The take's own action descriptions (written to ``TAKE.act``): hold, stop, rest, idle,
    gaze and the tension-change marker. Values that vary per use are edit lines."""
    rest = "\n".join(f"dof {d.name} {_num(d.rest_rad)}" for d in skeleton.dofs)
    sig = "\n".join(f"dof {s.name} {_num(s.default)}" for s in skeleton.signals
                    if s.name in ("balance_x_m", "balance_y_m"))
    idle_dofs = [n for n in (options.idle.signal, "balance_x_m") if n in skeleton.signal_names]
    if options.idle.sway_dof and options.idle.sway_dof in skeleton.dof_index_map:
        idle_dofs.append(options.idle.sway_dof)
    idle = "\n".join(f"dof {n} {_num(skeleton.rest_value(n))}" for n in dict.fromkeys(idle_dofs))
    gaze = "\n".join(f"dof {n} {_num(skeleton.rest_value(n))}"
                     for n in (options.gaze.yaw_dof, options.gaze.pitch_dof)
                     if n in skeleton.dof_index_map)
    empty = "<Pose>\nSetDuration ABS 0\n</Pose>"
    parts = [
        "# Actions of a live take (aer live): generated; values that vary are edit lines.",
        f"<Action> {HOLD}\n{empty}\n</Action>",
        f"<Action> {STOP}\n{empty}\n</Action>",
        f"<Action> {TENSION}\n{empty}\n</Action>",
        f"<Action> {REST}\n<Pose>\nSetDuration ABS {_num(options.rest_time_s)}\n{rest}\n"
        f"{sig}\n</Pose>\n</Action>",
    ]
    if idle:
        parts.append(f"<Action> {IDLE}\n<Pose>\nSetDuration ABS 1\n{idle}\n</Pose>\n</Action>")
    if gaze:
        parts.append(f"<Action> {GAZE}\n<Pose>\nSetDuration ABS {_num(options.gaze.time_s)}\n"
                     f"{gaze}\n</Pose>\n</Action>")
    return "\n\n".join(parts) + "\n"


@dataclass
class Pending:
    """An entry planned ahead, spliced when the stream reaches its start."""

    planned: Planned
    queued: bool  # a user action waiting for the previous one to end


@dataclass
class TakeRecord:
    """What a take consists of: entries (alias, action, start, script track), its edit
    lines in order, the generated actions' text and the inputs it was played with."""

    robot: str
    entries: list[tuple[str, str, float, str]]
    edit_lines: list[str]
    actions_text: str
    sketches: list[str]
    base_edits: list[str]
    action_paths: list[str]
    options: PlannerOptions
    end_s: float
    #: the scene's world objects (name -> x y z, m): shape-set targets may name them
    world: dict[str, tuple[float, float, float]] = field(default_factory=dict)


class LivePlanner:
    """See the module docstring. ``library`` maps action names to bound descriptions (the
    scene's and the shipped ones); the generated ``live_*`` actions are added here.

    ``solver``: the body shape solver (an :class:`~aer_robot.mpi.ShapeSolver`, e.g.
    ``sim.shape.BodyShapeSolver``) plugged into every plan as M2, as ``aer plan`` does; the
    intensity control needs it. ``world``: the scene's objects (shape-set targets).
    ``warm``: with a solver, plan each action that carries shape-set calls once at start
    (its shape data are read and its authored poses solved ahead, so a trigger solves only
    what a changed intensity asks). ``presolve``: after each intensity change, solve the
    poses of every shape-set action at the new intensity in a separate process
    (:class:`SolveAhead`; the session calls :meth:`background` after each control step), so
    that a trigger finds them solved; a trigger never waits for it. Call :meth:`close` to
    end the process."""

    def __init__(self, skeleton: Skeleton, library: Mapping[str, ActionDesc], *,
                 registry: Registry, sketches: Sequence[tuple[str, list[Attachment]]] = (),
                 edits: Sequence[tuple[str, list[Attachment]]] = (),
                 options: PlannerOptions | None = None, planner: Planner | None = None,
                 sketch_names: Sequence[str] = (), edit_paths: Sequence[str] = (),
                 action_paths: Sequence[str] = (), solver: ShapeSolver | None = None,
                 world: Mapping[str, tuple[float, float, float]] | None = None,
                 warm: bool = True, presolve: bool = False) -> None:
        from aer_robot.formats.actions import parse_actions
        from aer_robot.scene import bind_action

        self.skeleton = skeleton
        self.registry = registry
        self.options = options or PlannerOptions()
        self.actions_text = generated_actions_text(skeleton, self.options)
        act_path = f"{self.options.take_name}.act"
        generated = {n.name: bind_action(n, skeleton, registry)
                     for n in parse_actions(self.actions_text, act_path)}
        clash = sorted(set(generated) & set(library))
        if clash:
            raise InputError(library[clash[0]].loc, f"action {clash[0]!r}",
                             "a name that does not start with 'live_' (reserved for the "
                             "actions a live take generates)")
        self.library: dict[str, ActionDesc] = {**library, **generated}
        self.edits_name = f"edits:{self.options.take_name}.edits"
        self.edits_path = f"{self.options.take_name}.edits"
        self.take_lines: list[str] = []
        self._by_alias: dict[str, list[Attachment]] = {}
        self._all_take: list[Attachment] = []
        if planner is not None and solver is not None:
            raise ValueError("give the shape solver or a planner (with its solver), not both")
        base = planner or Planner(registry, solver=solver)
        self.solver: ShapeSolver | None = base.solver
        self._capture = ShapeCapture(base.solver) if base.solver is not None else None
        mpi = Planner(base.registry, solver=self._capture) if self._capture else base
        self.world: dict[str, tuple[float, float, float]] = {
            k: (float(v[0]), float(v[1]), float(v[2])) for k, v in (world or {}).items()}
        self.timeline = TakeTimeline(skeleton, list(sketches), list(edits), mpi,
                                     self.options.blend, self.world)
        #: the solve-ahead process (``presolve``; None without a solver that supports it)
        self.solve_ahead: SolveAhead | None = None
        self._ahead_due: float | None = None  # a new intensity, not yet taken up
        self._ahead_k = 1.0
        self._ahead_todo: list[str] = []  # actions whose requests at _ahead_k are to send
        self._ahead_capture = RequestCapture()
        self._ahead_timeline: TakeTimeline | None = None
        if presolve and base.solver is not None:
            try:
                self.solve_ahead = SolveAhead(base.solver, skeleton)
            except Exception as exc:  # no solving ahead: every trigger solves its own poses
                self.timeline.warn(f"live intensity: not solving ahead ({exc})")
            else:
                self._ahead_timeline = TakeTimeline(
                    skeleton, list(sketches), list(edits),
                    Planner(base.registry, solver=self._ahead_capture), self.options.blend,
                    self.world)
        #: per action name: its poses with shape-set calls (read from M2's requests)
        self._shape_poses: dict[str, dict[tuple[int, int, int], ShapePose]] = {}
        #: per action name: how long its first plan took (its solves: the solve-ahead order)
        self._shape_cost: dict[str, float] = {}
        #: per (alias, pose key): the intensity factor its lines restate (1: none written)
        self._intensity_written: dict[tuple[str, tuple[int, int, int]], float] = {}
        self._intensity_due = False
        self.intensity_horizon_s = 0.1
        self.seq = 0
        self.committed_s = 0.0
        self.pending: list[Pending] = []
        self.controls: dict[str, float | None] = {**NEUTRAL, "tension": None}
        self.idle_on = self.options.idle.enabled
        self._idle_side = 1.0
        self._rng = np.random.default_rng(self.options.idle.seed)
        self.stop_at: float | None = None
        self.plan_times_s: list[float] = []
        #: planning times of the plans in which the shape solver was asked (s)
        self.shape_plan_times_s: list[float] = []
        self.events: list[str] = []
        self._applied: dict[tuple[int, int, int, int], dict[str, float]] = {}
        self._tension_written: dict[str, float] = {}
        self.sketch_names = list(sketch_names)
        self.edit_paths = list(edit_paths)
        self.action_paths = list(action_paths)
        td = parse_pattern(f"* * * {self.options.tension_dofs}", skeleton,
                           SourceLocation("mapping"))
        self.tension_dofs = tuple(d for d in (td.dofs or skeleton.dof_names)
                                  if not skeleton.is_signal(d))
        self._sketch_calls = any(_has_shape_call(a.prop) for _, atts in [*sketches, *edits]
                                 for a in atts)
        if self._capture is not None and warm:
            for name, desc in self.library.items():
                if self._sketch_calls or any(_has_shape_call(p) for p in _desc_props(desc)):
                    self._shape_data(f"{name}.warm", desc)

    # ----- shape data (the intensity control) ------------------------------------------
    def uses_shape_data(self) -> bool:
        """Whether any action, sketch or edit line carries shape-solver data (SetReach,
        SetPosture, CreateRecoil, SetCharShapeParam, AdjustBalance): then the body shape
        solver must be plugged in for the take to re-plan as ``aer plan`` plans it."""
        for _, atts in [*self.timeline.sketches, *self.timeline.edits]:
            if any(_is_shape_data(a.prop) for a in atts):
                return True
        return any(_is_shape_data(p) for d in self.library.values() for p in _desc_props(d))

    def _record_shapes(self, action: str) -> None:
        """Read the shape data of the plan just made (M2's requests) into the cache."""
        cap = self._capture
        if cap is None:
            return
        poses: dict[tuple[int, int, int], ShapePose] = {}
        for label, props in cap.seen:
            flat: list[Property] = []
            ids: set[int] = set()
            for p in props:
                for src in p.sources or [p]:
                    if src.origin.channel_name == self.edits_name or id(src) in ids:
                        continue
                    ids.add(id(src))
                    flat.append(src)
            flat.sort(key=lambda q: q.origin.sort_key())
            first = next((i for i, q in enumerate(flat)
                          if q.name not in _NOT_RESTATED and "call" in q.values), None)
            if first is None:
                continue
            restate = tuple(q for q in flat[first:] if q.name not in _NOT_RESTATED
                            and ("call" in q.values or "params" in q.values))
            own = any(q.origin.level >= Level.POSE and q.name not in _NOT_RESTATED
                      for q in flat)
            key = (label.cycle, label.pose, max(label.rep, 0))
            poses[key] = ShapePose(*key, restate, own,
                                   max(q.origin.sort_key() for q in flat))
        cap.seen.clear()
        self._shape_poses[action] = poses

    def _shape_data(self, alias: str, desc: ActionDesc
                    ) -> dict[tuple[int, int, int], ShapePose]:
        """The poses of ``desc`` with shape-set calls; planned once to read them if not
        known yet (the real MPI and solver: it also solves the authored poses ahead)."""
        if self._capture is None:
            return {}
        have = self._shape_poses.get(desc.name)
        if have is None:
            self._capture.seen.clear()
            entry = ScriptEntry(desc, 0.0, alias, "live",
                                SourceLocation(f"{self.options.take_name}.scene"))
            extra = [(n, [a for a in atts if a.prop.category is not Category.SHAPE_SOLVER])
                     for n, atts in self._extra(alias)]
            op = self.timeline.plan(entry, extra)
            self._record_shapes(desc.name)
            self._shape_cost[desc.name] = op.plan_s  # mostly its poses' solves
            have = self._shape_poses[desc.name]
        return have

    def _intensity_lines(self, alias: str, desc: ActionDesc,
                         keys: set[tuple[int, int, int]] | None = None) -> bool:
        """Lines restating the shape data of the instance's poses (all, or ``keys``) at
        the present intensity factor, where what is written differs from it."""
        poses = self._shape_data(alias, desc)
        if not poses:
            return False
        k = self._knob()
        wrote = False
        cycles_done: set[int] = set()
        for key in sorted(poses):
            sp = poses[key]
            if keys is not None and key not in keys:
                continue
            if self._intensity_written.get((alias, key), 1.0) == k:
                continue
            if sp.pose_level:
                pattern = f"{alias} {sp.cycle} {sp.pose}"
                covered = [q for q in poses if q[:2] == key[:2]]
            else:
                if sp.cycle in cycles_done:
                    continue
                cycles_done.add(sp.cycle)
                pattern = f"{alias} {sp.cycle}"
                covered = [q for q in poses if q[0] == sp.cycle]
            level = Level.POSE if sp.pose_level else Level.CYCLE
            mine = (int(Channel.EDIT), int(level), len(self._all_take))
            if sp.last_key >= mine:
                self.timeline.warn(
                    f"live intensity on {alias} {key[:2]}: its shape data include a line "
                    f"that merges after the take's lines (merge key {sp.last_key}); that "
                    "line keeps its values")
            for src in sp.restate:
                self.add_line(restate_shape_line(src, pattern, k))
            for q in covered:
                self._intensity_written[(alias, q)] = k
            wrote = True
        return wrote

    # ----- edit lines ------------------------------------------------------------------
    def add_line(self, text: str) -> Attachment:
        """Append one line to the take's edits (bound exactly as ``aer plan`` will bind
        the written file: same channel, order and location)."""
        lineno = len(self.take_lines) + 1 + len(self._header())
        att = self._bind_line(text, lineno, len(self._all_take))
        self.take_lines.append(text)
        self._all_take.append(att)
        self._by_alias.setdefault(att.pattern.name, []).append(att)
        return att

    def _bind_line(self, text: str, lineno: int, order: int) -> Attachment:
        calls = parse_property_lines("\n" * (lineno - 1) + text + "\n", self.edits_path)
        if len(calls) != 1:
            raise ValueError(f"not one property line: {text!r}")
        call = calls[0]
        ptxt = call.pattern.text if call.pattern else "{*}"
        ploc = call.pattern.loc if call.pattern else call.loc
        pattern = parse_pattern(ptxt, self.skeleton, ploc)
        level = Level(pattern.depth - 1)
        prop = bind(call, Origin(Channel.EDIT, self.edits_name, level, order, ptxt, call.loc),
                    self.registry)
        return Attachment(prop, pattern)

    @staticmethod
    def _header() -> list[str]:
        return ["# Edits of a live take (aer live), in the order they were made.",
                "# Per action instance: the live controls when it was planned, then changes."]

    def _extra(self, alias: str) -> list[tuple[str, list[Attachment]]]:
        return [(self.edits_name, list(self._by_alias.get(alias, [])))]

    # ----- entries -------------------------------------------------------------------
    def _entry(self, action: str, start_s: float, track: str) -> ScriptEntry:
        desc = self.library[action]
        alias = alias_for(action, self.seq)
        self.seq += 1
        return ScriptEntry(desc, start_s, alias, track,
                           SourceLocation(f"{self.options.take_name}.scene"))

    def _control_lines(self, alias: str, desc: ActionDesc) -> None:
        """The live controls at planning time, as lines addressing the instance."""
        tempo = float(self.controls["tempo"] or 1.0)
        if tempo != 1.0:
            self.add_line(f"SetDuration {{{alias}}} REL {_num(tempo)}")
            self.add_line(f"SetHoldTime {{{alias}}} REL {_num(tempo)}")
        extent = float(self.controls["extent"] or 1.0)
        if extent != 1.0:
            self.add_line(f"VaryExtent {{{alias}}} REL {_num(extent)}")
        amp = float(self.controls["amplitude"] or 1.0)
        if amp != 1.0:
            self.add_line(f"VaryAmplitude {{{alias}}} REL {_num(amp)}")
        knob = self.controls["tension"]
        if knob is not None:
            self._tension_written[alias] = knob
            for dof in desc.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {_num(t)} nm")
        self._intensity_lines(alias, desc)

    def _plan(self, entry: ScriptEntry) -> Planned:
        self._collect_ahead()  # the solutions that have arrived (never waits for more)
        if self._capture is not None:
            self._capture.seen.clear()
        op = self.timeline.plan(entry, self._extra(entry.name))
        self.plan_times_s.append(op.plan_s)
        if self._capture is not None:
            if self._capture.seen:
                self.shape_plan_times_s.append(op.plan_s)
            self._record_shapes(entry.action.name)
        return op

    def _user_end(self) -> float:
        """When the last user action (running or queued) ends."""
        end = self.committed_s
        for inst in self.timeline.instances:
            if inst.kind in ("action", "rest") and inst.end_s > end:
                end = inst.end_s
        for p in self.pending:
            if p.planned.kind in ("action", "rest"):
                els = [e for v in p.planned.elements.values() for e in v]
                end = max(end, max((e.end_s for e in els), default=p.planned.start_s))
        return end

    def _drop_pending(self, keep: str = "none") -> None:
        if keep == "none":
            self.pending = []
        elif keep == "queued":
            self.pending = [p for p in self.pending if p.queued]

    # ----- events --------------------------------------------------------------------
    def trigger(self, action: str, at_s: float, mode: Mode = "cut") -> str:
        """Trigger an action (``cut``: interrupt what runs, clear the queue; ``queue``: start
        when the last user action ends, at most ``queue_depth`` ahead: a further one
        replaces the last). Returns the instance alias."""
        if action not in self.library or action.startswith("live_"):
            raise KeyError(action)
        at = max(at_s, self.committed_s)
        if mode == "cut":
            self._drop_pending()
            entry = self._entry(action, at, "live")
            self._control_lines(entry.name, entry.action)
            self.pending.append(Pending(self._plan(entry), queued=False))
            self.events.append(f"{at:.3f} trigger {entry.name}")
            return entry.name
        queued = [p for p in self.pending if p.queued]
        if len(queued) >= self.options.queue_depth:
            self.pending.remove(queued[-1])
        self.pending = [p for p in self.pending if p.queued or p.planned.kind not in ("idle",)]
        start = max(at, self._user_end())
        entry = self._entry(action, start, "live")
        self._control_lines(entry.name, entry.action)
        self.pending.append(Pending(self._plan(entry), queued=True))
        self.events.append(f"{at:.3f} queue {entry.name} at {start:.3f}")
        return entry.name

    def command(self, name: str, at_s: float) -> str:
        """hold, rest, stop, idle_on, idle_off, idle_toggle."""
        at = max(at_s, self.committed_s)
        if name in ("hold", "stop", "rest"):
            self._drop_pending()
            action = {"hold": HOLD, "stop": STOP, "rest": REST}[name]
            entry = self._entry(action, at, "live")
            if name == "rest":
                self._control_lines(entry.name, entry.action)
                self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
                self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
            if name in ("hold", "stop"):
                self.idle_on = False
            if name == "stop":
                self.stop_at = at + self.options.blend.blend_s
            self.pending.append(Pending(self._plan(entry), queued=False))
            self.events.append(f"{at:.3f} {name} {entry.name}")
            return entry.name
        if name == "idle_on":
            self.idle_on = True
        elif name == "idle_off":
            self.idle_on = False
        elif name == "idle_toggle":
            self.idle_on = not self.idle_on
        else:
            raise KeyError(name)
        self.events.append(f"{at:.3f} {name}")
        return name

    def set_control(self, name: str, value: float, at_s: float) -> None:
        """Set a continuous control (see the module docstring for what each does)."""
        if name not in CONTROLS:
            raise KeyError(name)
        if not math.isfinite(value):
            raise ValueError(f"{name}: {value} is not a finite number")
        lo, hi = LIMITS.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise ValueError(f"{name}: {value:g} outside [{lo:g}, {hi:g}]")
        at = max(at_s, self.committed_s)
        old = self.controls.get(name)
        if old == value:
            return
        self.controls[name] = value
        self.events.append(f"{at:.3f} {name} = {value:g}")
        if name == "intensity":
            # applied lazily (advance): just before a pose it changes is streamed, so a
            # knob swept over many control steps re-plans each affected action once
            self._intensity_due = self._capture is not None
            if self.solve_ahead is not None:
                self._ahead_due = value  # sent by background(), after the step's push
            return
        if name in ("balance_x", "balance_y"):
            if not self.idle_on:
                self._idle_shift(at, amplitude=0.0)
            return
        if name == "amplitude":
            self._refresh_pending()
            return
        running = [i for i in self.timeline.instances
                   if i.kind in ("action", "rest", "gaze", "idle") and i.cut_s is None
                   and i.end_s > at + splice.EPS_S]
        for inst in running:
            if self._future_pose_lines(inst, name, at):
                self.timeline.replan_from(inst, at, self._extra(inst.alias))
        if name == "tension":
            values = {d: tension_at(self.skeleton, d, value) for d in self.tension_dofs}
            entry = self._entry(TENSION, at, "controls")
            for d, t in values.items():
                self.add_line(f"SetTension {{{entry.name} * * {d}}} ABS {_num(t)} nm")
            self.pending.insert(0, Pending(self._plan(entry), queued=False))
        self._refresh_pending()

    def gaze(self, yaw_rad: float, pitch_rad: float, at_s: float) -> str | None:
        """Turn the head toward (yaw, pitch), blending from its present motion."""
        sk = self.skeleton
        g = self.options.gaze
        if GAZE not in self.library:
            return None
        at = max(at_s, self.committed_s)
        self.pending = [p for p in self.pending if p.planned.kind != "gaze"]
        entry = self._entry(GAZE, at, "gaze")
        self._control_lines(entry.name, entry.action)
        for dof, v in ((g.yaw_dof, yaw_rad), (g.pitch_dof, pitch_rad)):
            if dof in sk.dof_index_map:
                lo, hi = sk.limits(dof)
                self.add_line(f"SetDOFValue {{{entry.name} 0 0 {dof}}} ABS "
                              f"{_num(min(max(v, lo), hi))}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
        self.pending.append(Pending(self._plan(entry), queued=False))
        self.events.append(f"{at:.3f} gaze {entry.name}")
        return entry.name

    # ----- mid-action changes ----------------------------------------------------------
    def _future_pose_lines(self, inst: Instance, name: str, at: float) -> bool:
        """Lines for the poses of ``inst`` that have not started by ``at``."""
        poses = self._pose_starts(inst)
        future = sorted(k for k, s in poses.items() if s >= at - splice.EPS_S)
        if not future:
            return False
        wrote = False
        for c, p, r in future:
            applied = self._applied.setdefault((inst.action_id, c, p, r), {})
            pat = f"{inst.alias} {c} {p} * {r}"
            if name == "tempo":
                new = float(self.controls["tempo"] or 1.0)
                base = applied.get("tempo", self._snapshot(inst, "tempo"))
                if new != base:
                    ratio = new / base
                    self.add_line(f"SetDuration {{{pat}}} REL {_num(ratio)}")
                    self.add_line(f"SetHoldTime {{{pat}}} REL {_num(ratio)}")
                    applied["tempo"] = new
                    wrote = True
            elif name == "extent":
                new = float(self.controls["extent"] or 1.0)
                base = applied.get("extent", self._snapshot(inst, "extent"))
                if new != base and inst.kind == "action":
                    self.add_line(f"VaryExtent {{{pat}}} REL {_num(new / base)}")
                    applied["extent"] = new
                    wrote = True
            elif name == "tension":
                knob = self.controls["tension"]
                if knob is None:
                    continue
                for dof in sorted(inst.tracks):
                    if dof in self.tension_dofs:
                        t = tension_at(self.skeleton, dof, knob)
                        self.add_line(f"SetTension {{{inst.alias} {c} {p} {dof} {r}}} ABS "
                                      f"{_num(t)} nm")
                        wrote = True
        return wrote

    def _snapshot(self, inst: Instance, name: str) -> float:
        """The value a control had for ``inst`` as a whole (its action-level lines)."""
        return self._action_level(inst.alias)[name]

    def _action_level(self, alias: str) -> dict[str, float]:
        """Products of an instance's action-level REL lines: its tempo, extent, amplitude."""
        have = {"tempo": 1.0, "extent": 1.0, "amplitude": 1.0}
        for a in self._by_alias.get(alias, []):
            if a.pattern.depth != 1 or a.prop.combine.value != "REL":
                continue
            if a.prop.name == "SetDuration":
                have["tempo"] *= float(a.prop.values["value"])
            elif a.prop.name == "VaryExtent":
                have["extent"] *= float(a.prop.values["extent"])
            elif a.prop.name == "VaryAmplitude":
                have["amplitude"] *= float(a.prop.values["amplitude"])
        return have

    def _refresh_pending(self) -> None:
        """Re-plan what is planned ahead with the present controls (queued user actions
        keep their order and start when the one before ends)."""
        keep: list[Pending] = []
        for p in self.pending:
            entry = p.planned.entry
            if p.planned.kind == "action":
                self._retarget(entry)
            if p.queued:
                entry.start_s = max(self.committed_s, self._user_end_before(keep))
            keep.append(Pending(self._plan(entry), p.queued))
        self.pending = keep

    def _user_end_before(self, earlier: Sequence[Pending]) -> float:
        end = self.committed_s
        for inst in self.timeline.instances:
            if inst.kind in ("action", "rest"):
                end = max(end, inst.end_s)
        for p in earlier:
            if p.planned.kind in ("action", "rest"):
                els = [e for v in p.planned.elements.values() for e in v]
                end = max(end, max((e.end_s for e in els), default=p.planned.start_s))
        return end

    def _retarget(self, entry: ScriptEntry) -> None:
        """Lines bringing a not yet started instance to the present controls."""
        alias = entry.name
        have = self._action_level(alias)
        for name, prop in (("tempo", "SetDuration"), ("extent", "VaryExtent"),
                           ("amplitude", "VaryAmplitude")):
            want = float(self.controls[name] or 1.0)
            if abs(want - have[name]) > 1e-12:
                ratio = want / have[name]
                self.add_line(f"{prop} {{{alias}}} REL {_num(ratio)}")
                if name == "tempo":
                    self.add_line(f"SetHoldTime {{{alias}}} REL {_num(ratio)}")
        knob = self.controls["tension"]
        if knob is not None and self._tension_written.get(alias) != knob:
            self._tension_written[alias] = knob
            for dof in entry.action.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {_num(t)} nm")
        self._intensity_lines(alias, entry.action)

    # ----- intensity ------------------------------------------------------------------
    def _knob(self) -> float:
        v = self.controls["intensity"]
        return 1.0 if v is None else float(v)

    def _pose_starts(self, inst: Instance) -> dict[tuple[int, int, int], float]:
        starts: dict[tuple[int, int, int], float] = {}
        for tr in inst.tracks:
            for e in self.timeline.elements_of(inst, tr):
                lb = e.label
                if lb.cycle < 0 or lb.pose < 0:
                    continue
                key = (lb.cycle, lb.pose, max(lb.rep, 0))
                starts[key] = min(starts.get(key, math.inf), e.start_s)
        return starts

    def _future_keys(self, inst: Instance, at: float,
                     starts: Mapping[tuple[int, int, int], float] | None = None
                     ) -> set[tuple[int, int, int]]:
        """Shape pose keys of ``inst`` whose lines may still change: none of the poses the
        line addresses (every repetition of the pose; for a cycle line, every pose of the
        cycle) has started by ``at``."""
        starts = self._pose_starts(inst) if starts is None else starts
        out: set[tuple[int, int, int]] = set()
        for key, sp in self._shape_poses.get(inst.entry.action.name, {}).items():
            group = [s for q, s in starts.items()
                     if q[0] == key[0] and (not sp.pose_level or q[1] == key[1])]
            if group and min(group) >= at - splice.EPS_S:
                out.add(key)
        return out

    def _stale(self, alias: str, action: str,
               keys: set[tuple[int, int, int]] | None = None) -> list[tuple[int, int, int]]:
        k = self._knob()
        return [q for q in self._shape_poses.get(action, {})
                if (keys is None or q in keys) and self._intensity_written.get((alias, q), 1.0)
                != k]

    def _apply_intensity(self, until_s: float, next_s: float) -> None:
        """Bring running and planned-ahead actions to the present intensity from their next
        pose, once that pose starts within ``intensity_horizon_s`` of ``until_s`` (the change
        stays due until every affected action has it)."""
        horizon = until_s + self.intensity_horizon_s
        left = False
        for inst in self.timeline.instances:
            if inst.cut_s is not None or inst.end_s <= next_s + splice.EPS_S:
                continue
            starts = self._pose_starts(inst)
            stale = self._stale(inst.alias, inst.entry.action.name,
                                self._future_keys(inst, next_s, starts))
            if not stale:
                continue
            if min(starts.get(q, math.inf) for q in stale) > horizon:
                left = True
                continue
            if self._intensity_lines(inst.alias, inst.entry.action, set(stale)):
                self._capture_clear()
                self._collect_ahead()
                self.timeline.replan_from(inst, next_s, self._extra(inst.alias))
        for i, p in enumerate(self.pending):
            entry = p.planned.entry
            if not self._stale(entry.name, entry.action.name):
                continue
            if p.planned.start_s > horizon:
                left = True
                continue
            self._intensity_lines(entry.name, entry.action)
            self.pending[i] = Pending(self._plan(entry), p.queued)
        self._intensity_due = left

    def _ahead_order(self) -> list[str]:
        """The shape-set actions to solve ahead: those running or planned ahead first (a
        lazy re-plan needs them), then the rest, costliest first (a trigger that comes
        before the process is done then solves only a cheap pose itself)."""
        first = [i.entry.action.name for i in self.timeline.instances
                 if i.cut_s is None and i.end_s > self.committed_s]
        first += [p.planned.entry.action.name for p in self.pending]
        rest = sorted(self._shape_poses, key=lambda n: -self._shape_cost.get(n, 0.0))
        return [n for n in dict.fromkeys([*first, *rest])
                if self._shape_poses.get(n) and n in self.library]

    def _ahead_requests(self, name: str, k: float) -> list[ShapeRequest]:
        """The shape requests of action ``name`` at intensity ``k`` (its poses with
        shape-set calls): planned with scratch lines (never the take's) by the planner with
        the request-capturing solver, which solves nothing (about a millisecond)."""
        tl = self._ahead_timeline
        poses = self._shape_poses.get(name)
        if tl is None or not poses:
            return []
        alias = f"{name}.ahead"
        atts: list[Attachment] = []
        for key in sorted(poses):
            sp = poses[key]
            pat = f"{alias} {sp.cycle} {sp.pose}" if sp.pose_level else f"{alias} {sp.cycle}"
            for src in sp.restate:
                atts.append(self._bind_line(restate_shape_line(src, pat, k), 1,
                                            10 ** 9 + len(atts)))
        entry = ScriptEntry(self.library[name], 0.0, alias, "live",
                            SourceLocation(f"{self.options.take_name}.scene"))
        self._ahead_capture.requests.clear()
        tl.plan(entry, [(self.edits_name, atts)])
        return [r for r in self._ahead_capture.requests
                if (r.label.cycle, r.label.pose, max(r.label.rep, 0)) in poses]

    def background(self, budget_s: float = 0.001) -> None:
        """Work between control steps (the session calls it after each push; never blocks):
        after an intensity change, gather the shape requests of the shape-set actions at the
        new value, one action after another while ``budget_s`` lasts (at least one per
        call), and send them to the solve-ahead process; keep the solutions it has sent
        back. A newer value abandons what is left of an older one (a swept knob costs one
        action's gathering per step)."""
        sa = self.solve_ahead
        if sa is None:
            return
        if self._ahead_due is not None:
            self._ahead_k, self._ahead_due = self._ahead_due, None
            sa.new_generation()
            # k = 1: the authored poses, solved at start (warm)
            self._ahead_todo = self._ahead_order() if self._ahead_k != 1.0 else []
        t0 = time.perf_counter()
        while self._ahead_todo:
            name = self._ahead_todo.pop(0)
            with contextlib.suppress(Exception):  # solving ahead is an optimisation
                sa.submit(self._ahead_requests(name, self._ahead_k))
            if time.perf_counter() - t0 >= budget_s:
                break
        self._collect_ahead()

    def _collect_ahead(self) -> None:
        if self.solve_ahead is not None:
            self.solve_ahead.pump()

    @property
    def presolved(self) -> int:
        """Shape-set poses solved ahead and added to the solver (benchmarks)."""
        return 0 if self.solve_ahead is None else self.solve_ahead.imported

    def wait_presolved(self, timeout_s: float = 120.0) -> bool:
        """Gather and send everything due and block until the solve-ahead process has
        solved it and the solutions are in the solver (tests, benchmarks). True when all
        arrived (also without solving ahead: nothing to wait for)."""
        sa = self.solve_ahead
        if sa is None:
            return True
        self.background(budget_s=math.inf)
        return sa.wait(timeout_s)

    def close(self) -> None:
        """End the solve-ahead process (if any)."""
        if self.solve_ahead is not None:
            self.solve_ahead.close()
            self._ahead_due = None
            self._ahead_todo = []

    def _capture_clear(self) -> None:
        if self._capture is not None:
            self._capture.seen.clear()

    # ----- idle ----------------------------------------------------------------------
    def _idle_shift(self, at: float, amplitude: float | None = None) -> None:
        o = self.options.idle
        if IDLE not in self.library:
            return
        sk = self.skeleton
        vary = 0.2 if o.seed else 0.0
        amp = o.amplitude_m if amplitude is None else amplitude
        a = amp * (1 + vary * float(self._rng.uniform(-1, 1))) * self._idle_side
        period = o.period_s * (1 + vary * float(self._rng.uniform(-1, 1)))
        self._idle_side = -self._idle_side
        entry = self._entry(IDLE, at, "idle")
        bx = float(self.controls["balance_x"] or 0.0)
        by = float(self.controls["balance_y"] or 0.0)
        values: dict[str, float] = {}
        if "balance_y_m" in sk.signal_names:
            values["balance_y_m"] = by
        if "balance_x_m" in sk.signal_names:
            values["balance_x_m"] = bx
        if o.signal in sk.signal_names:
            values[o.signal] = values.get(o.signal, 0.0) + a
        if o.sway_dof in sk.dof_index_map and amp > 0:
            values[o.sway_dof] = sk.rest_value(o.sway_dof) + o.sway_rad * (a / amp)
        for track, v in values.items():
            lo, hi = sk.limits(track)
            self.add_line(f"SetDOFValue {{{entry.name} 0 0 {track}}} ABS "
                          f"{_num(min(max(v, lo), hi))}")
        self.add_line(f"SetDuration {{{entry.name} 0 0 *}} ABS {_num(0.6 * period)}")
        self.add_line(f"SetHoldTime {{{entry.name} 0 0 *}} ABS {_num(0.4 * period)}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
        self._intensity_lines(entry.name, entry.action)
        self.pending.append(Pending(self._plan(entry), queued=False))

    def _user_busy(self, t: float) -> bool:
        if any(p.planned.kind in ("action", "rest") for p in self.pending):
            return True
        return any(i.kind in ("action", "rest") and i.end_s > t + splice.EPS_S
                   for i in self.timeline.instances)

    # ----- the stream ----------------------------------------------------------------
    def advance(self, until_s: float, next_s: float) -> list[Instance]:
        """The stream will next send samples up to ``until_s``; splice every planned entry
        that starts by then, in (start, sequence) order. ``next_s`` is the first time not
        yet streamed (nothing before it changes). Schedules the next idle shift."""
        self.committed_s = next_s
        if self.idle_on and self.stop_at is None and not self._user_busy(next_s):
            idle = [i for i in self.timeline.instances if i.kind == "idle"]
            last_end = max((i.end_s for i in idle), default=-math.inf)
            pending_idle = any(p.planned.kind == "idle" for p in self.pending)
            if not pending_idle and last_end <= until_s + splice.EPS_S:
                self._idle_shift(max(next_s, last_end))
        if self._intensity_due:
            self._apply_intensity(until_s, next_s)
        done: list[Instance] = []
        while True:
            due = [p for p in self.pending if p.planned.start_s <= until_s + splice.EPS_S]
            if not due:
                break
            p = min(due, key=lambda q: (q.planned.start_s, q.planned.seq))
            self.pending.remove(p)
            if p.planned.start_s < next_s - splice.EPS_S:  # late: move to now and re-plan
                p.planned.entry.start_s = next_s
                p = Pending(self._plan(p.planned.entry), p.queued)
            inst = self.timeline.splice(p.planned)
            if inst.kind == "tension":
                self.timeline.apply_tension(inst, tension_values(
                    inst.alias, self._extra(inst.alias), self.skeleton))
            done.append(inst)
        return done

    @property
    def brep(self) -> BRep:
        return self.timeline.brep

    def take(self, end_s: float) -> TakeRecord:
        """The recording: every spliced entry, every line (dead ones included so that the
        merge order of the rest is what it was live)."""
        entries = [(i.alias, i.entry.action.name, i.start_s, i.entry.track)
                   for i in self.timeline.instances]
        return TakeRecord(
            robot=self.skeleton.robot, entries=entries,
            edit_lines=[*self._header(), *self.take_lines], actions_text=self.actions_text,
            sketches=self.sketch_names, base_edits=self.edit_paths,
            action_paths=self.action_paths, options=self.options, end_s=end_s,
            world=dict(self.world))


def write_take(record: TakeRecord, directory: Path) -> Path:
    """Write ``NAME.scene``, ``NAME.edits`` and ``NAME.act`` of a take into ``directory``;
    returns the scene path. ``aer plan NAME.scene`` re-plans it (``set timeline take``)."""
    import os

    directory.mkdir(parents=True, exist_ok=True)
    name = record.options.take_name
    (directory / f"{name}.act").write_text(record.actions_text, encoding="utf-8")
    (directory / f"{name}.edits").write_text("\n".join(record.edit_lines) + "\n",
                                             encoding="utf-8")

    def rel(p: str) -> str:
        path = Path(p)
        if not path.exists():
            return p  # a shipped name
        try:
            out = os.path.relpath(path.resolve(), directory.resolve())
        except ValueError:
            out = str(path.resolve())
        if any(ch.isspace() for ch in out):
            raise InputError(SourceLocation(p), "a path with spaces",
                             "action, sketch and edit paths without spaces (scene files "
                             "cannot name them)")
        return out

    b = record.options.blend
    lines = [
        f"# A live take recorded by aer live ({record.end_s:.2f} s). Re-plan it with",
        f"#   aer plan {name}.scene -o plan.json",
        f"robot {record.robot}",
        "set timeline take",
        f"set live_blend_s {_num(b.blend_s)}",
        f"set live_max_start_slope {_num(b.max_start_slope)}",
        f"set live_tension_ramp_s {_num(b.tension_ramp_s)}",
        "actions " + " ".join([f"{name}.act", *(rel(p) for p in record.action_paths)]),
    ]
    lines += [f"object {n} {_num(x)} {_num(y)} {_num(z)}"
              for n, (x, y, z) in record.world.items()]
    lines += [f"sketch {rel(s)}" for s in record.sketches]
    lines += [f"edits {rel(e)}" for e in record.base_edits]
    lines.append(f"edits {name}.edits")
    tracks: dict[str, list[tuple[str, str, float]]] = {}
    for alias, action, start, track in record.entries:
        tracks.setdefault(track, []).append((alias, action, start))
    for track, ents in tracks.items():
        lines.append(f"track {track}")
        for alias, action, start in sorted(ents, key=lambda x: x[2]):
            lines.append(f"  {_num(start)} {action} as {alias}")
    path = directory / f"{name}.scene"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def replan_take(scene: str | Path, *, robot: str | None = None,
                registry: Registry | None = None, solver: ShapeSolver | None = None
                ) -> BRep:
    """Load a take's scene and plan it with the take timeline (what ``aer plan`` does for
    ``set timeline take`` once dispatched there; ``solver`` is the body shape solver it
    plugs in). Returns the BRep."""
    from aer_robot.formats.scene import read_scene
    from aer_robot.live.timeline import plan_take
    from aer_robot.scene import find_scene, load_scene

    path = find_scene(str(scene))
    inputs = load_scene(path, robot=robot, registry=registry)
    node = read_scene(path)
    inputs.meta["settings"] = {k: t.text for k, t in node.settings.items()}
    planner = Planner(registry, solver=solver) if registry is not None or solver else None
    return plan_take(inputs, planner)


__all__ = [
    "CONTROLS", "LIMITS", "GazeOptions", "IdleOptions", "LivePlanner", "PlannerOptions",
    "RequestCapture", "ShapeCapture", "ShapePose", "SolveAhead", "TakeRecord",
    "generated_actions_text", "replan_take", "restate_shape_line", "tension_at", "write_take",
]
