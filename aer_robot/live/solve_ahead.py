"""Solving shape-set poses ahead (thesis 5.5, 10.2.6): a stand-in solver that keeps M2's
requests, the solve-ahead process with its own copy of the shape solver, and the wrapper
that keeps what the live planner's solver was asked (docs/live.md)."""

from __future__ import annotations

import contextlib
import io
import os
import pickle
import socket
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any, Final

from aer_robot.brep import BRep
from aer_robot.labels import Label
from aer_robot.live.stream_errors import STREAM_ERRORS
from aer_robot.mpi import ShapeRequest, ShapeSolver
from aer_robot.properties.base import Property
from aer_robot.skeleton import Skeleton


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
_AHEAD_MAIN: Final = ("import sys; from aer_robot.live.solve_ahead import _solve_ahead_main; "
                      "_solve_ahead_main(int(sys.argv[1]))")

#: what starting the solve-ahead process raises: the solver cannot solve ahead or does not
#: pickle (TypeError, AttributeError for a local class, PicklingError, RecursionError), or
#: no process or socket can be made (OSError)
SOLVE_AHEAD_START_ERRORS: Final = (TypeError, AttributeError, pickle.PicklingError, OSError,
                                   RuntimeError, ValueError)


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
                except (*STREAM_ERRORS, pickle.PicklingError):
                    pass  # solving ahead is an optimisation: the trigger solves the pose
            if not work:
                conn.send(("idle", read, None))
    except (EOFError, OSError, KeyboardInterrupt):
        return  # the live planner has gone
    except (*STREAM_ERRORS, pickle.PickleError, ImportError, AttributeError) as exc:
        # the solver or a job did not unpickle (a class the process cannot import), or it
        # failed outside a pose: reported to the live planner (SolveAhead.error)
        with contextlib.suppress(OSError, ValueError):
            conn.send(("error", 0, repr(exc)))


def _stop_ahead(proc: subprocess.Popen[bytes], conn: Connection) -> None:
    with contextlib.suppress(OSError, ValueError):  # gone, or the connection closed
        conn.send_bytes(pickle.dumps(None))
    deadline = time.monotonic() + 2.0
    while proc.poll() is None and time.monotonic() < deadline:
        with contextlib.suppress(OSError, EOFError, ValueError):  # drain: it may be sending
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
    ``import_solution(key, solution)``, as ``aer_robot.sim.shape.BodyShapeSolver`` does).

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

    def filter_plan(self, brep: BRep) -> list[str]:
        """The solver's plan filter where it has one (the MPI's F step): a take's actions
        are filtered as a scene's plan is, so the take re-plans to the performed motion."""
        run = getattr(self.solver, "filter_plan", None)
        return [] if run is None else list(run(brep))
