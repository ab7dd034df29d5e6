"""What every time-planner operator works on (thesis 8.2.2): the BRep, each action's elements,
the script order, the steps taken, and the checks of links (8.1.3) and time syncs."""

from __future__ import annotations

import math
from collections.abc import Sequence

from aer_robot.brep import SPACER_TRACK, BRep, Provenance, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.timeplanner.model import (
    CHANNEL,
    PROPERTY,
    ActionInstance,
    SyncLink,
    TimeSync,
    base_start_of,
)


class TimelineState:
    """The shared state of one run of the planner; the operators are its subclasses."""

    def __init__(self, brep: BRep, instances: Sequence[ActionInstance],
                 spacers_push: bool) -> None:
        self.brep = brep
        self.spacers_push = spacers_push
        self.steps: list[str] = []
        self.stretch_s = 0.0
        self.contraction_s = 0.0
        # An action's elements: its DOF/signal elements and the spacer-track placeholders
        # of its empty poses (pauses inside the action); gap spacers (id -1) are no action.
        self.by_action: dict[int, list[TransitionElement]] = {}
        for e in brep.all_elements(include_spacers=True):
            if e.track != SPACER_TRACK or e.action_id >= 0:
                self.by_action.setdefault(e.action_id, []).append(e)
        self.names: dict[int, str] = {}
        seen: set[int] = set()
        for inst in instances:
            if inst.action_id in seen:
                raise PlanError(f"time planner: action id {inst.action_id} ({inst.name}) is "
                                "listed twice in the script's action instances")
            seen.add(inst.action_id)
            self.names[inst.action_id] = inst.name
        scripted = sorted(instances, key=lambda a: (a.script_start_s, a.action_id))
        order = [a.action_id for a in scripted]
        extras = sorted((aid for aid in self.by_action if aid not in seen and aid >= 0),
                        key=lambda aid: (min(base_start_of(e) for e in self.by_action[aid]), aid))
        for aid in extras:
            self.names[aid] = self.by_action[aid][0].label.action
        self.order = order + extras
        self.rank = {aid: i for i, aid in enumerate(self.order)}
        self.base_of: dict[int, SyncLink] = {}
        self.first_start0 = {aid: min(e.start_s for e in els)
                             for aid, els in self.by_action.items()}

    # ----- naming ------------------------------------------------------------------
    def aname(self, aid: int) -> str:
        if aid < 0:
            return "spacer"
        return f"{self.names.get(aid, '?')} (action {aid})"

    def note(self, e: TransitionElement, attr: str, level: str, params: str) -> None:
        e.note(attr, Provenance(property=PROPERTY, channel=CHANNEL, level=level, params=params))

    def elements(self, aid: int) -> list[TransitionElement]:
        return self.by_action.get(aid, [])

    def first_start(self, aid: int) -> float:
        return min(e.start_s for e in self.elements(aid))

    def last_end(self, aid: int) -> float:
        return max(e.end_s for e in self.elements(aid))

    def warn(self, text: str) -> None:
        self.steps.append(text)
        self.brep.warnings.append(text)

    # ----- validation --------------------------------------------------------------
    def check_known(self, aid: int, what: str) -> None:
        if aid not in self.names:
            known = ", ".join(self.aname(a) for a in self.order) or "none"
            raise PlanError(f"time planner: {what} names unknown action {aid} (known: {known})")

    def link_graph(self, links: Sequence[SyncLink]) -> dict[int, list[SyncLink]]:
        targets_of: dict[int, list[SyncLink]] = {}
        self.base_of = {}
        for ln in links:
            if ln.kind not in ("start", "end", "relative"):
                raise PlanError(f"sync link {ln}: kind must be start, end or relative")
            self.check_known(ln.base, f"sync link {ln.kind}")
            self.check_known(ln.target, f"sync link {ln.kind}")
            if not math.isfinite(ln.offset_s):
                raise PlanError(f"sync link {ln}: offset must be finite")
            if ln.target in self.base_of:
                other = self.base_of[ln.target]
                raise PlanError(
                    f"sync links: {self.aname(ln.target)} is the target of two links "
                    f"({other.kind} from {self.aname(other.base)} and {ln.kind} from "
                    f"{self.aname(ln.base)}); an action can follow only one base"
                )
            self.base_of[ln.target] = ln
            targets_of.setdefault(ln.base, []).append(ln)
        # Each target has one base, so a cycle is a base chain that comes back to itself.
        cleared: set[int] = set()
        for start in self.base_of:
            chain: list[int] = []
            on_chain: set[int] = set()
            aid = start
            while aid in self.base_of and aid not in cleared:
                if aid in on_chain:
                    cyc = [*chain[chain.index(aid):], aid]
                    names = " -> ".join(self.aname(a) for a in reversed(cyc))
                    raise PlanError(f"sync links form a cycle: {names}; "
                                    "a chain of links must start at an unlinked action")
                chain.append(aid)
                on_chain.add(aid)
                aid = self.base_of[aid].base
            cleared.update(chain)
        return targets_of

    def check_syncs(self, syncs: Sequence[TimeSync]) -> None:
        seen: dict[int, TimeSync] = {}
        for sy in syncs:
            self.check_known(sy.action_id, "time sync")
            if sy.option not in (1, 2, 3):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: option must be 1, 2 "
                                f"or 3 (8.1.3), got {sy.option!r}")
            if sy.edge not in ("start", "end"):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: edge must be start "
                                f"or end, got {sy.edge!r}")
            if not (math.isfinite(sy.time_s) and sy.time_s >= 0):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: time must be a "
                                f"finite time >= 0 s, got {sy.time_s}")
            if not self.elements(sy.action_id):
                raise PlanError(f"time sync: {self.aname(sy.action_id)} has no elements on "
                                f"robot {self.brep.skeleton.robot}")
            if sy.action_id in seen:
                raise PlanError(f"time sync: {self.aname(sy.action_id)} is synchronised twice "
                                f"({seen[sy.action_id].time_s:.3f} s and {sy.time_s:.3f} s)")
            seen[sy.action_id] = sy
