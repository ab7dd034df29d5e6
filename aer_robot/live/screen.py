"""The live screen of ``aer live`` (issue 15.1; thesis 10.2.6): what the puppeteer sees.

Drawn with ``rich``: the key map, the actions running and queued, the controls, every
input's counters and the latest events with what became of them. It never delays a control
cycle: a separate process (``python -m aer_robot.live.screen``) draws, and the session hands
it a bounded snapshot from :meth:`LiveScreen.on_idle` only when the slack before the next
cycle allows (``skipped`` counts the rest). Log lines go with the next snapshot. Why and how:
docs/live.md, "The live screen" and "aer_robot/live/screen.py".
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Mapping
from multiprocessing.connection import Connection
from typing import Any

from rich.console import Console, Group, RenderableType
from rich.live import Live
from rich.table import Table
from rich.text import Text

from aer_robot.live.input_map import Action
from aer_robot.live.session import LiveSession, LiveSnapshot

#: the counters shown per input: (InputStats key, column heading)
COUNTERS = (("received", "received"), ("accepted", "accepted"), ("unknown", "unknown"),
            ("out_of_range", "out of range"), ("rate_limited", "rate-limited"),
            ("unauthorised", "unauthorised"), ("malformed", "malformed"),
            ("over_bound", "per-cycle bound"))

#: the controls shown, in order (None: never set, the character's own)
SHOWN_CONTROLS = ("tempo", "tension", "extent", "amplitude", "intensity")


def action_text(action: Action) -> str:
    """A mapping's command word as the mapping file writes it (``trigger wave``)."""
    if action.kind in ("trigger", "queue"):
        return f"{action.kind} {action.name}"
    if action.kind == "command":
        return action.name.replace("_", " ")
    if action.kind == "set":
        return f"set {action.name} {action.value:g}"
    if action.kind == "nudge":
        return f"nudge {action.name} {action.value:+g}"
    return f"gaze {action.value:g} {action.value2:g}"


def key_label(key: str) -> str:
    return {" ": "space", "\t": "tab"}.get(key, key)


def _number(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, fmt)


def render(snap: LiveSnapshot | None, *, title: str, keymap: Mapping[str, str],
           feed_rows: int = 10) -> RenderableType:
    """The screen for ``snap`` (None: before the session started: banner and keys only)."""
    banner = Text()
    banner.append("aer live", style="bold")
    banner.append(f"  {title}")
    banner.append("   q stops (soft stop, the take is written), Ctrl-C interrupts",
                  style="dim")
    keys = Text("keys: ", style="bold")
    for i, (k, what) in enumerate(keymap.items()):
        if i:
            keys.append("  ")
        keys.append(key_label(k), style="bold cyan")
        keys.append(f" {what}")
    parts: list[RenderableType] = [banner, keys]
    if snap is None:
        parts.append(Text("starting...", style="dim"))
        return Group(*parts)
    state = Text()
    state.append(f"t {snap.t_s:8.2f} s", style="bold")
    state.append(f"   {snap.rate_hz:g} Hz   running: ")
    state.append(", ".join(snap.running) or "-", style="green")
    state.append("   queued: ")
    state.append(", ".join(snap.queued) or "-", style="yellow")
    state.append(f"   idle {'on' if snap.idle_on else 'off'}")
    parts.append(state)
    c = snap.controls
    controls = Text()
    for name in SHOWN_CONTROLS:
        controls.append(f"{name} ", style="bold")
        controls.append(f"{_number(c.get(name))}   ")
    yaw, pitch = snap.gaze_rad
    controls.append("gaze ", style="bold")
    controls.append(f"yaw {yaw:.2f} pitch {pitch:.2f} rad   ")
    controls.append("balance ", style="bold")
    controls.append(f"x {_number(c.get('balance_x'), '.3f')} "
                    f"y {_number(c.get('balance_y'), '.3f')} m")
    parts.append(controls)
    session = Text(f"events {snap.events}   rejected by the planner {snap.rejected}   "
                   f"errors {snap.errors}   late rows {snap.late_rows}")
    parts.append(session)
    table = Table(box=None, pad_edge=False, show_edge=False, header_style="bold")
    table.add_column("input")
    for _, heading in COUNTERS:
        table.add_column(heading, justify="right")
    for name, counts in snap.inputs.items():
        table.add_row(name, *(str(counts.get(key, 0)) for key, _ in COUNTERS))
    parts.append(table)
    parts.append(Text("events (latest last):", style="bold"))
    lines = list(snap.feed)[-feed_rows:]
    feed = Table.grid(padding=(0, 2))
    feed.add_column(justify="right")
    feed.add_column()
    feed.add_column()
    feed.add_column()
    for line in lines:
        style = "green" if line.outcome == "ok" else "red"
        feed.add_row(f"{line.t_s:.2f}", line.source, line.what,
                     Text(line.outcome, style=style))
    parts.append(feed if lines else Text("  (none yet)", style="dim"))
    return Group(*parts)


class LiveScreen:
    """The screen (module docstring). ``keymap``: key -> command, in the mapping's order;
    ``title``: the banner's text (scene, robot, output). Use :meth:`start` before the
    session runs, :meth:`attach` with the session, :meth:`on_idle` as the session's idle
    hook, :meth:`log` as its log and :meth:`stop` at the end (the last state is drawn and
    stays on the terminal; the drawing process has ended when it returns)."""

    def __init__(self, keymap: Mapping[Any, Action], *, title: str, rate_hz: float = 10.0,
                 feed_rows: int = 10) -> None:
        self.keymap = {str(k): action_text(a) for k, a in keymap.items()}
        self.title = title
        self.period_s = 1.0 / rate_hz
        self.feed_rows = feed_rows
        self.session: LiveSession | None = None
        #: snapshots sent and drawn, gaps skipped because too short for a hand-over
        self.sent = 0
        self.drawn = 0
        self.skipped = 0
        self._costs: deque[float] = deque(maxlen=16)
        self._last_wall = -math.inf
        self._pending_log: list[str] = []
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self.active = False
        #: why the drawing process is gone (None while it draws)
        self.error: str | None = None

    def start(self) -> None:
        """Start the drawing process and show the banner and key map."""
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "aer_robot.live.screen", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env,
                start_new_session=True)
        finally:
            theirs.close()
        self._conn = Connection(mine.detach())
        self.active = True
        self._send(("setup", self.title, self.keymap, self.feed_rows))
        self._send(("draw", None, []))

    def attach(self, session: LiveSession) -> None:
        self.session = session

    def log(self, line: str) -> None:
        """A log line: printed above the screen with the next snapshot (printed at once
        when the screen is not up)."""
        if self.active:
            self._pending_log.append(line)
        else:
            with contextlib.suppress(OSError, ValueError):
                print(line, flush=True)

    def cost_s(self) -> float:
        """What a hand-over is expected to take: the slowest of the recent ones (each gap
        too short forgets the oldest, down to the latest, which it then halves)."""
        return max(self._costs, default=0.0)

    def _acks(self) -> bool:
        """Read the drawing process's acknowledgements; whether it has drawn all sent."""
        assert self._conn is not None
        try:
            while self._conn.poll(0):
                self._conn.recv()
                self.drawn += 1
        except (EOFError, OSError) as exc:
            self._gone(f"the screen process has gone ({exc!r})")
        return self.drawn >= self.sent

    def on_idle(self, slack_s: float) -> None:
        """The session's idle hook: hand a snapshot over if one is due, the previous one is
        drawn and the hand-over fits in ``slack_s``."""
        if not self.active or time.perf_counter() - self._last_wall < self.period_s:
            return
        if not self._acks():
            return  # the previous snapshot is still being drawn
        if slack_s <= max(self.cost_s() * 1.5, 0.0005):
            self.skipped += 1
            if len(self._costs) > 1:
                self._costs.popleft()
            elif self._costs:  # a one-off slow hand-over must not hold the screen still
                self._costs[0] *= 0.5
            return
        self._handover()

    def _handover(self) -> None:
        t0 = time.perf_counter()
        snap = self.session.snapshot() if self.session is not None and \
            self.session.started else None
        lines, self._pending_log = self._pending_log, []
        self._send(("draw", snap, lines))
        self._last_wall = time.perf_counter()
        self._costs.append(self._last_wall - t0)

    def _send(self, msg: tuple[Any, ...]) -> None:
        if self._conn is None or not self.active:
            return
        try:
            self._conn.send_bytes(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))
            if msg[0] == "draw":
                self.sent += 1
        except OSError as exc:
            self._gone(f"the screen process has gone ({exc!r})")

    def _gone(self, why: str) -> None:
        self.error = self.error or why
        self.active = False
        for line in self._pending_log:
            self.log(line)
        self._pending_log = []

    def stop(self, timeout_s: float = 10.0) -> None:
        """Draw the final state, end the drawing process and wait for it (idempotent)."""
        if self._proc is None:
            return
        if self.active:
            self._handover()
            self._send(("stop",))
        self.active = False
        proc, self._proc = self._proc, None
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        for line in self._pending_log:  # what came after the drawing process ended
            self.log(line)
        self._pending_log = []


def _draw_main(fd: int) -> int:
    """The drawing process: render what arrives on ``fd`` until told to stop."""
    import signal

    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):  # the session ends us
        signal.signal(sig, signal.SIG_IGN)
    conn = Connection(fd)
    console = Console(highlight=False)
    live = Live(console=console, auto_refresh=False, transient=False,
                redirect_stdout=False, redirect_stderr=False)
    title, keymap, feed_rows = "", {}, 10
    live.start()
    try:
        while True:
            try:
                msg = pickle.loads(conn.recv_bytes())
            except (EOFError, OSError):
                return 0
            if msg[0] == "setup":
                _, title, keymap, feed_rows = msg
            elif msg[0] == "draw":
                _, snap, lines = msg
                for line in lines:
                    console.print(line, markup=False, highlight=False)
                live.update(render(snap, title=title, keymap=keymap, feed_rows=feed_rows),
                            refresh=True)
                with contextlib.suppress(OSError):
                    conn.send(1)
            else:
                return 0
    finally:
        live.stop()


__all__ = ["COUNTERS", "LiveScreen", "action_text", "render"]

if __name__ == "__main__":
    sys.exit(_draw_main(int(sys.argv[1])))
