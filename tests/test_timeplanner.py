"""Tests of the time planner (thesis 8.1.3, 8.1.4, 8.2; Tables 8.1 and 8.2)."""

from __future__ import annotations

import random
import time
from collections.abc import Sequence

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aer_robot.brep import SPACER_TRACK, BRep, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.labels import Label
from aer_robot.skeleton import Skeleton, load_skeleton
from aer_robot.timeplanner import (
    ActionInstance,
    SyncLink,
    TimeSync,
    plan_time,
    spacers_for_gaps,
)

SK: Skeleton = load_skeleton("aer_humanoid")
ARM = ("l_shoulder_roll", "l_elbow_pitch", "l_wrist_pitch")


def el(track: str, action: str, aid: int, pose: int, start: float, d: float = 1.0,
       h: float = 0.0, *, base_start: float | None = None, bd: float | None = None,
       bh: float | None = None, cycle: int = 0, rep: int = 0) -> TransitionElement:
    """An element as the MPI leaves it: base layout tags plus the edited timing."""
    e = TransitionElement(
        track=track, label=Label(action, cycle, pose, track, rep), action_id=aid,
        start_s=start, duration_s=d, hold_s=h,
        base_duration_s=d if bd is None else bd, base_hold_s=h if bh is None else bh,
    )
    e.tags["base_start_s"] = start if base_start is None else base_start
    return e


def action(brep: BRep, name: str, aid: int, t0: float, tracks: Sequence[str],
           poses: Sequence[tuple[float, float]], *, dscale: float | Sequence[float] = 1.0,
           hscale: float | Sequence[float] = 1.0, succession: float = 0.0
           ) -> list[list[TransitionElement]]:
    """Lay out an action's poses sequentially from t0 (the base layout), then apply
    duration/hold scales (per pose or for all) and a forward succession (k x offset for
    the k-th track) the way the MPI does: durations change, starts do not, except that
    successions shift starts."""
    out: list[list[TransitionElement]] = []
    t = t0
    for k, (d, h) in enumerate(poses):
        ds = dscale if isinstance(dscale, float) else dscale[k]
        hs = hscale if isinstance(hscale, float) else hscale[k]
        row = []
        for j, tr in enumerate(tracks):
            e = el(tr, name, aid, k, t + j * succession, d * ds, h * hs, base_start=t,
                   bd=d, bh=h)
            brep.add_transition_element(e)
            row.append(e)
        out.append(row)
        t += d + h
    return out


def inst(aid: int, name: str, start: float, track: str | None = None) -> ActionInstance:
    """An action instance; by default on a script track of its own (layered actions)."""
    return ActionInstance(action_id=aid, name=name, script_track=track or f"track{aid}",
                          script_start_s=start)


def add_spacers(brep: BRep, spans: Sequence[tuple[float, float]]) -> list[TransitionElement]:
    sps = spacers_for_gaps(spans)
    for s in sps:
        brep.add_transition_element(s)
    return sps


def starts(row: Sequence[TransitionElement]) -> list[float]:
    return [e.start_s for e in row]


def uncovered_gaps(brep: BRep) -> list[tuple[float, float]]:
    covered, gaps = 0.0, []
    for e in sorted(brep.all_elements(include_spacers=True), key=lambda x: x.start_s):
        if e.start_s > covered + 1e-7:
            gaps.append((covered, e.start_s))
        covered = max(covered, e.end_s)
    return gaps


def assert_sorted(brep: BRep) -> None:
    for tr in [*brep.tracks.values(), brep.spacers]:
        keys = [(e.start_s, e.end_s) for e in tr]
        assert keys == sorted(keys)


# ----- ScaleLocal --------------------------------------------------------------------
def test_thesis_example_durations_x18_holds_x3_two_pose_action() -> None:
    b = BRep(SK)
    rows = action(b, "wave", 0, 2.0, ARM[:2], [(1.0, 0.5), (1.0, 0.5)], dscale=1.8, hscale=3.0)
    plan_time(b, [inst(0, "wave", 2.0)], contract=False)
    # Each pose now spans 1.8 + 1.5 = 3.3 s (scale 2.2); pose 1 starts where pose 0 ends,
    # which is also the thesis's linear scale about the origin: 2 + 1.5 x 2.2.
    assert starts(rows[0]) == pytest.approx([2.0, 2.0])
    assert starts(rows[1]) == pytest.approx([2.0 + 1.5 * 2.2] * 2)
    assert rows[1][0].start_s == pytest.approx(rows[0][0].end_s)
    b.validate()


def test_uniform_scale_is_the_thesis_linear_scale_about_the_origin() -> None:
    b = BRep(SK)
    rows = action(b, "wave", 0, 1.0, ARM, [(0.6, 0.2), (0.4, 0.4), (0.8, 0.0)],
                  dscale=1.5, hscale=1.5, succession=0.1)
    before = [e.start_s for r in rows for e in r]
    plan_time(b, [inst(0, "wave", 1.0)], contract=False)
    after = [e.start_s for r in rows for e in r]
    assert after == pytest.approx([1.0 + (s - 1.0) * 1.5 for s in before])


def test_common_shift_of_first_pose_is_kept_as_the_origin() -> None:
    # All DOFs of the first pose have a succession offset (0.3, 0.6): the origin is the
    # start of the action's first element, which keeps its start (thesis 8.2.2).
    b = BRep(SK)
    rows = action(b, "wave", 0, 0.0, ARM[:2], [(1.0, 0.0), (1.0, 0.0)], dscale=2.0)
    for row in rows:
        for j, e in enumerate(row):
            e.start_s += 0.3 * (j + 1)
    before = [e.start_s for r in rows for e in r]
    plan_time(b, [inst(0, "wave", 0.0)], stretch=False, contract=False)
    after = [e.start_s for r in rows for e in r]
    assert after == pytest.approx([0.3 + (s - 0.3) * 2.0 for s in before])


def test_scaling_one_pose_pushes_later_poses_without_overlap_or_gap() -> None:
    b = BRep(SK)
    rows = action(b, "reach", 0, 0.0, ARM, [(1.0, 0.0), (1.0, 0.5), (0.5, 0.0)],
                  dscale=[1.0, 2.0, 1.0])
    report = plan_time(b, [inst(0, "reach", 0.0)], stretch=False, contract=False)
    assert starts(rows[0]) == pytest.approx([0.0] * 3)
    assert starts(rows[1]) == pytest.approx([1.0] * 3)
    assert starts(rows[2]) == pytest.approx([1.0 + 2.5] * 3)
    for a, c in zip(rows[1], rows[2], strict=True):
        assert c.start_s == pytest.approx(a.end_s)  # exact warp: no gap, no overlap
    b.validate()
    assert report.stretch_s == 0.0
    assert any("ScaleLocal reach (action 0)" in s for s in report.steps)


def test_gap_between_base_poses_scales_with_previous_pose() -> None:
    b = BRep(SK)
    p0 = el("l_elbow_pitch", "a", 0, 0, 0.0, 2.0, 0.0, bd=1.0)  # scaled x2
    p1 = el("l_elbow_pitch", "a", 0, 1, 1.5, 1.0, 0.0)  # 0.5 s base gap after pose 0
    for e in (p0, p1):
        b.add_transition_element(e)
    plan_time(b, [inst(0, "a", 0.0)], stretch=False, contract=False)
    assert p1.start_s == pytest.approx(2.0 + 0.5 * 2.0)


def test_succession_offsets_are_scaled_with_their_pose_and_kept_without_scale() -> None:
    b = BRep(SK)
    rows = action(b, "bow", 0, 0.0, ARM, [(1.0, 0.0), (1.0, 0.0)], dscale=[2.0, 1.0],
                  succession=0.2)
    plan_time(b, [inst(0, "bow", 0.0)], stretch=False, contract=False)
    assert starts(rows[0]) == pytest.approx([0.0, 0.4, 0.8])  # offsets x2
    assert starts(rows[1]) == pytest.approx([2.0, 2.2, 2.4])  # after pose 0, offsets x1

    b2 = BRep(SK)
    rows2 = action(b2, "bow", 0, 0.0, ARM, [(1.0, 0.0), (1.0, 0.0)], succession=0.2)
    before = [e.start_s for r in rows2 for e in r]
    report = plan_time(b2, [inst(0, "bow", 0.0)])
    assert [e.start_s for r in rows2 for e in r] == pytest.approx(before)
    assert not any(e.provenance for r in rows2 for e in r)
    assert report.steps == ()


def test_succession_lags_follow_the_transition_scale_not_the_holds() -> None:
    # durations x2, holds x5: the pose spans 2.0 + 1.0 = 3.0 s (x2.5) but the 0.1 s lags
    # between joints are part of the transition and become 0.2 s.
    b = BRep(SK)
    rows = action(b, "bow", 0, 0.0, ARM, [(1.0, 0.2), (1.0, 0.2)], dscale=2.0, hscale=5.0,
                  succession=0.1)
    plan_time(b, [inst(0, "bow", 0.0)], contract=False)
    assert starts(rows[0]) == pytest.approx([0.0, 0.2, 0.4])
    assert starts(rows[1]) == pytest.approx([3.0, 3.2, 3.4])
    for a, c in zip(rows[0], rows[1], strict=True):
        assert c.start_s == pytest.approx(a.end_s)
    assert "lags x2.000" in rows[1][0].provenance["start_s"][0].params


def test_empty_pose_placeholders_belong_to_their_action() -> None:
    # An empty pose (a pause inside an action) is a spacer-track element of the action:
    # scaled with it, it moves the poses after it; it does not block layered actions.
    b = BRep(SK)
    rows = action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(1.0, 0.0)])
    pause = el(SPACER_TRACK, "wave", 0, 1, 1.0, 2.0, 0.0, bd=1.0)  # pause x2
    b.add_transition_element(pause)
    last = el("l_elbow_pitch", "wave", 0, 2, 2.0, 1.0, 0.0)
    b.add_transition_element(last)
    nod = action(b, "nod", 1, 1.2, ("neck_yaw",), [(0.5, 0.0)])  # layered, inside the pause
    report = plan_time(b, [inst(0, "wave", 0.0), inst(1, "nod", 1.2)])
    assert rows[0][0].start_s == 0.0
    assert pause.start_s == 1.0
    assert last.start_s == pytest.approx(3.0)
    assert nod[0][0].start_s == pytest.approx(1.2)
    assert report.stretch_s == 0.0
    b.validate()


def test_local_scale_false_element_keeps_its_start() -> None:
    b = BRep(SK)
    rows = action(b, "wave", 0, 0.0, ARM[:2], [(1.0, 0.0), (1.0, 0.0)], dscale=[1.5, 1.0])
    fixed = rows[1][1]
    fixed.tags["local_scale"] = False
    fixed.start_s = 1.6  # the animator placed it; it must not move for the local scale
    plan_time(b, [inst(0, "wave", 0.0)], stretch=False, contract=False)
    assert fixed.start_s == pytest.approx(1.6)
    assert rows[1][0].start_s == pytest.approx(1.5)
    assert "start_s" not in fixed.provenance


# ----- action-to-action links (8.1.3, 8.2.1) -------------------------------------------
def lunge_and_punch(b: BRep, *, lunge_scale: float = 1.0, punch_start: float = 0.7
                    ) -> tuple[list[list[TransitionElement]], list[list[TransitionElement]]]:
    lunge = action(b, "lunge", 0, 0.0, ("l_hip_pitch", "l_knee_pitch"),
                   [(1.0, 0.0), (1.0, 0.0)], dscale=lunge_scale)
    punch = action(b, "punch", 1, punch_start, ("r_shoulder_pitch", "r_elbow_pitch"),
                   [(0.5, 0.0), (0.5, 0.0)])
    return lunge, punch


INSTANCES = [inst(0, "lunge", 0.0, "legs"), inst(1, "punch", 0.7, "arms")]


def test_start_link_puts_target_start_at_base_start_plus_offset() -> None:
    b = BRep(SK)
    _lunge, punch = lunge_and_punch(b)
    plan_time(b, INSTANCES, [SyncLink("start", 0, 1, 0.2)], contract=False)
    assert starts(punch[0]) == pytest.approx([0.2, 0.2])
    assert starts(punch[1]) == pytest.approx([0.7, 0.7])  # rigid shift
    assert any(p.params.endswith("start link: punch (action 1) starts lunge (action 0) +0.200 s")
               for p in punch[0][0].provenance["start_s"])


def test_end_link_puts_target_end_at_base_end_after_its_own_scale() -> None:
    b = BRep(SK)
    lunge, punch = lunge_and_punch(b, lunge_scale=1.5)
    for row in punch:
        for e in row:
            e.duration_s *= 2.0  # punch scaled x2: 2 s long
    plan_time(b, INSTANCES, [SyncLink("end", 0, 1)], contract=False)
    lunge_end = max(e.end_s for r in lunge for e in r)
    assert lunge_end == pytest.approx(3.0)
    assert max(e.end_s for r in punch for e in r) == pytest.approx(lunge_end)
    assert starts(punch[1]) == pytest.approx([2.0, 2.0])  # locally scaled, then shifted
    b.validate()


def test_relative_link_keeps_offset_scaled_by_base_average_scale() -> None:
    b = BRep(SK)
    _lunge, punch = lunge_and_punch(b, lunge_scale=2.0, punch_start=0.5)
    plan_time(b, INSTANCES, [SyncLink("relative", 0, 1)], contract=False)
    assert starts(punch[0]) == pytest.approx([1.0, 1.0])  # 0.5 s offset x 2


def test_link_chain_recurses_and_targets_are_processed_once() -> None:
    b = BRep(SK)
    lunge_and_punch(b)
    kick = action(b, "kick", 2, 5.0, ("r_hip_pitch",), [(1.0, 0.0), (1.0, 0.0)],
                  dscale=[2.0, 1.0])
    report = plan_time(b, [*INSTANCES, inst(2, "kick", 5.0)],
                       [SyncLink("start", 0, 1), SyncLink("start", 1, 2, 0.5)], contract=False)
    assert starts(kick[0]) == pytest.approx([0.5])  # linked to punch, which starts at 0
    assert starts(kick[1]) == pytest.approx([2.5])  # locally scaled, then shifted
    assert sum(s.startswith("ScaleLocal kick") for s in report.steps) == 1
    assert sum("link: kick (action 2)" in s for s in report.steps) == 1


def test_link_cycle_raises_and_leaves_brep_untouched() -> None:
    b = BRep(SK)
    lunge_and_punch(b, lunge_scale=2.0)
    before = b.dumps()
    with pytest.raises(PlanError, match="cycle"):
        plan_time(b, INSTANCES, [SyncLink("start", 0, 1), SyncLink("end", 1, 0)])
    assert b.dumps() == before
    with pytest.raises(PlanError, match="cycle"):
        plan_time(b, INSTANCES, [SyncLink("start", 0, 0)])


def test_bad_links_raise() -> None:
    b = BRep(SK)
    lunge_and_punch(b)
    with pytest.raises(PlanError, match="unknown action 7"):
        plan_time(b, INSTANCES, [SyncLink("start", 0, 7)])
    with pytest.raises(PlanError, match="target of two links"):
        plan_time(b, [*INSTANCES, inst(2, "x", 3.0)],
                  [SyncLink("start", 0, 1), SyncLink("end", 2, 1)])


# ----- StretchTimeline -----------------------------------------------------------------
def test_stretch_removes_overlap_and_shifts_later_actions_on_other_tracks() -> None:
    b = BRep(SK)
    a = action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(2.0, 0.0)], dscale=1.2)  # ends 2.4
    c = action(b, "point", 1, 2.0, ("l_elbow_pitch", "r_shoulder_roll"), [(1.0, 0.0)])
    nod = action(b, "nod", 2, 2.5, ("neck_yaw",), [(1.0, 0.0)])
    early = action(b, "look", 3, 1.0, ("head_pitch",), [(2.0, 0.0)])
    report = plan_time(b, [inst(0, "wave", 0.0), inst(1, "point", 2.0), inst(2, "nod", 2.5),
                           inst(3, "look", 1.0)])
    assert a[0][0].start_s == 0.0
    assert starts(c[0]) == pytest.approx([2.4, 2.4])
    assert nod[0][0].start_s == pytest.approx(2.9)
    assert early[0][0].start_s == 1.0  # started before the overlap: held
    assert report.stretch_s == pytest.approx(0.4)
    b.validate()
    prov = c[0][0].provenance["start_s"][-1]
    assert (prov.property, prov.channel, prov.level) == ("TimePlanner", "planner",
                                                         "StretchTimeline")
    assert prov.params.startswith("+0.400 s: overlap with {wave 0 0 l_elbow_pitch 0} on "
                                  "l_elbow_pitch")


def test_stretch_moves_pose_members_that_started_before_the_overlap() -> None:
    b = BRep(SK)
    action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(2.0, 0.0)], dscale=1.2)
    c = action(b, "point", 1, 1.8, ("neck_yaw", "l_elbow_pitch"), [(1.0, 0.0)],
               succession=0.2)  # neck at 1.8, elbow at 2.0
    plan_time(b, [inst(0, "wave", 0.0), inst(1, "point", 1.8)])
    assert starts(c[0]) == pytest.approx([2.2, 2.4])  # the whole pose moved +0.4
    b.validate()


def test_stretch_resolves_chains_of_overlaps_on_many_tracks() -> None:
    b = BRep(SK)
    rng = random.Random(3)
    n = 0
    for k in range(30):
        tracks = rng.sample((*ARM, "neck_yaw", "head_pitch"), 2)
        action(b, f"a{k}", k, k * 0.5, tracks, [(0.5, 0.1)], dscale=rng.uniform(0.5, 3.0),
               succession=0.1)
        n += 1
    plan_time(b, [inst(k, f"a{k}", k * 0.5) for k in range(n)])
    b.validate()
    assert_sorted(b)


# ----- ContractTimeline and spacers ----------------------------------------------------
def test_contract_removes_gap_from_shortening_but_keeps_spacer_gap() -> None:
    b = BRep(SK)
    a = action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(2.0, 0.0)], dscale=0.5)  # ends 1
    c = action(b, "nod", 1, 2.0, ("neck_yaw",), [(1.0, 0.0)])
    d = action(b, "bow", 2, 4.0, ("chest_pitch",), [(1.0, 0.0)])
    (sp,) = add_spacers(b, [(0.0, 2.0), (2.0, 3.0), (4.0, 5.0)])
    assert (sp.start_s, sp.end_s) == (3.0, 4.0)
    report = plan_time(b, [inst(0, "wave", 0.0), inst(1, "nod", 2.0), inst(2, "bow", 4.0)])
    assert a[0][0].start_s == 0.0
    assert c[0][0].start_s == pytest.approx(1.0)  # the 1 s gap made by shortening is closed
    assert (sp.start_s, sp.end_s) == pytest.approx((2.0, 3.0))  # the script's gap is kept
    assert d[0][0].start_s == pytest.approx(3.0)
    assert report.contraction_s == pytest.approx(1.0)
    assert c[0][0].provenance["start_s"][-1].level == "ContractTimeline"
    assert uncovered_gaps(b) == []


def test_contract_closes_a_gap_before_the_first_element() -> None:
    b = BRep(SK)
    a = action(b, "wave", 0, 1.5, ("l_elbow_pitch",), [(1.0, 0.0)])
    plan_time(b, [inst(0, "wave", 1.5)])
    assert a[0][0].start_s == 0.0
    b2 = BRep(SK)
    a2 = action(b2, "wave", 0, 1.5, ("l_elbow_pitch",), [(1.0, 0.0)])
    add_spacers(b2, [(1.5, 2.5)])
    plan_time(b2, [inst(0, "wave", 1.5)])
    assert a2[0][0].start_s == 1.5


def test_lengthened_spacer_and_action_push_past_a_kept_gap() -> None:
    def build() -> tuple[BRep, list[list[TransitionElement]], TransitionElement]:
        b = BRep(SK)
        action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(2.0, 0.0)], dscale=1.5)  # ends 3
        y = action(b, "nod", 1, 3.0, ("neck_yaw",), [(1.0, 0.0)])
        (sp,) = add_spacers(b, [(0.0, 2.0), (3.0, 4.0)])
        sp.duration_s *= 2.0  # the gap is scaled too: [2, 4]
        return b, y, sp

    b, y, sp = build()
    plan_time(b, [inst(0, "wave", 0.0), inst(1, "nod", 3.0)])
    # universal scaling x1.5 / x2: the action pushes the spacer, the spacer pushes nod.
    assert (sp.start_s, sp.end_s) == pytest.approx((3.0, 5.0))
    assert y[0][0].start_s == pytest.approx(5.0)
    b2, y2, _sp2 = build()
    plan_time(b2, [inst(0, "wave", 0.0), inst(1, "nod", 3.0)], spacers_push=False)
    assert y2[0][0].start_s == pytest.approx(3.0)


def test_spacers_for_gaps() -> None:
    sps = spacers_for_gaps([(1.0, 2.0), (1.5, 3.0), (4.0, 5.0), (5.0, 6.0)])
    assert [(s.start_s, s.end_s) for s in sps] == [(0.0, 1.0), (3.0, 4.0)]
    for s in sps:
        assert s.track == SPACER_TRACK and s.action_id == -1 and s.label == Label("spacer")
        assert s.base_duration_s == s.duration_s and s.tags["base_start_s"] == s.start_s
    assert spacers_for_gaps([]) == []
    with pytest.raises(PlanError):
        spacers_for_gaps([(2.0, 1.0)])


# ----- SynchWithTimeline ---------------------------------------------------------------
def two_in_a_row(b: BRep) -> tuple[list[list[TransitionElement]], list[list[TransitionElement]]]:
    a = action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(1.0, 0.0), (1.0, 0.0)])  # [0, 2]
    c = action(b, "point", 1, 2.0, ("l_elbow_pitch", "neck_yaw"), [(1.0, 0.0)])  # [2, 3]
    return a, c


ROW = [inst(0, "wave", 0.0), inst(1, "point", 2.0)]


def test_sync_option1_overlap_raises_naming_the_action() -> None:
    b = BRep(SK)
    two_in_a_row(b)
    before = b.dumps()
    with pytest.raises(PlanError, match=r"point \(action 1\).*2\.000 s to 1\.500 s.*wave"):
        plan_time(b, ROW, syncs=[TimeSync(1, 1.5, 1)])
    assert b.dumps() == before  # nothing half-applied


def test_sync_option1_moving_later_leaves_a_gap() -> None:
    b = BRep(SK)
    a, c = two_in_a_row(b)
    plan_time(b, ROW, syncs=[TimeSync(1, 3.0, 1)])
    assert starts(c[0]) == pytest.approx([3.0, 3.0])
    assert a[1][0].end_s == pytest.approx(2.0)
    assert uncovered_gaps(b) == [pytest.approx((2.0, 3.0))]


def test_sync_option1_earlier_without_overlap_is_a_shift() -> None:
    b = BRep(SK)
    action(b, "wave", 0, 0.0, ("l_elbow_pitch",), [(2.0, 0.0)])
    c = action(b, "nod", 1, 2.0, ("neck_yaw",), [(1.0, 0.0)])
    plan_time(b, [inst(0, "wave", 0.0), inst(1, "nod", 2.0)], syncs=[TimeSync(1, 1.0, 1)])
    assert c[0][0].start_s == pytest.approx(1.0)


def test_sync_option2_scales_to_avoid_overlap_and_leaves_gap_when_later() -> None:
    b = BRep(SK)
    a, c = two_in_a_row(b)
    plan_time(b, ROW, syncs=[TimeSync(1, 1.5, 2)])
    assert starts(c[0]) == pytest.approx([1.5, 1.5])
    assert starts(a[1]) == pytest.approx([0.75])
    assert [e.duration_s for r in a for e in r] == pytest.approx([0.75, 0.75])
    assert c[0][0].duration_s == 1.0  # the synchronised action is not scaled
    b.validate()
    prov = a[0][0].provenance["duration_s"][-1]
    assert prov.level == "SynchWithTimeline"

    b2 = BRep(SK)
    a2, c2 = two_in_a_row(b2)
    plan_time(b2, ROW, syncs=[TimeSync(1, 2.5, 2)])
    assert starts(c2[0]) == pytest.approx([2.5, 2.5])
    assert [e.duration_s for r in a2 for e in r] == [1.0, 1.0]
    assert uncovered_gaps(b2) == [pytest.approx((2.0, 2.5))]


def test_sync_option3_fills_a_gap_by_scaling() -> None:
    b = BRep(SK)
    a, c = two_in_a_row(b)
    report = plan_time(b, ROW, syncs=[TimeSync(1, 3.0, 3)])
    assert starts(c[0]) == pytest.approx([3.0, 3.0])
    assert [e.start_s for r in a for e in r] == pytest.approx([0.0, 1.5])
    assert [e.duration_s for r in a for e in r] == pytest.approx([1.5, 1.5])
    assert uncovered_gaps(b) == []
    assert any("option 3" in s and "x1.500" in s for s in report.steps)


def test_sync_end_edge_and_successive_syncs_anchor_on_the_previous_one() -> None:
    b = BRep(SK)
    a, c = two_in_a_row(b)
    d = action(b, "bow", 2, 3.0, ("chest_pitch",), [(1.0, 0.0)])  # [3, 4]
    plan_time(b, [*ROW, inst(2, "bow", 3.0)],
              syncs=[TimeSync(2, 6.0, 3, "end"), TimeSync(1, 2.0, 3)])
    assert a[1][0].end_s == pytest.approx(2.0)  # segment [0, 2) unchanged: already there
    assert starts(c[0]) == pytest.approx([2.0, 2.0])
    assert d[0][0].end_s == pytest.approx(6.0)  # [2, 5) -> [2, 5): point x3, bow at 5
    assert c[0][0].duration_s == pytest.approx(3.0)
    b.validate()


def test_conflicting_syncs_raise() -> None:
    b = BRep(SK)
    two_in_a_row(b)
    with pytest.raises(PlanError, match="conflict"):
        plan_time(b, ROW, syncs=[TimeSync(1, 2.0, 1), TimeSync(0, 3.0, 1)])
    with pytest.raises(PlanError, match="synchronised twice"):
        plan_time(b, ROW, syncs=[TimeSync(1, 2.0, 1), TimeSync(1, 3.0, 1)])


# ----- provenance, report, performance -------------------------------------------------
def test_provenance_and_report() -> None:
    b = BRep(SK)
    rows = action(b, "wave", 0, 0.0, ARM[:1], [(1.0, 0.0), (1.0, 0.0)], dscale=[2.0, 1.0])
    report = plan_time(b, [inst(0, "wave", 0.0)])
    (p,) = rows[1][0].provenance["start_s"]
    assert (p.property, p.channel, p.level) == ("TimePlanner", "planner", "ScaleLocal")
    assert p.params.startswith("+1.000 s: local scale x1.000 of pose (cycle 0, rep 0, pose 1)")
    assert "start_s" not in rows[0][0].provenance
    text = str(report)
    assert text.startswith("time planner: 1 step(s)")
    assert "ScaleLocal wave (action 0)" in text


def test_sixty_second_performance_plans_in_milliseconds() -> None:
    # Six script tracks of sequential actions (3-6 DOFs, 2-4 poses, time edits x0.7-1.4,
    # some successions, some scripted pauses) over 60 s: ~3000 elements, hundreds of
    # overlaps to stretch away. The bound is loose for busy CI machines; typically tens of ms.
    b = BRep(SK)
    rng = random.Random(7)
    names = SK.track_names
    groups = [names[0:5], names[5:9], names[9:18], names[18:27], names[27:33], names[33:39]]
    instances, spans = [], []
    aid = 0
    for g in groups:
        t = rng.uniform(0.0, 0.5)
        while t < 60.0:
            trs = rng.sample(g, min(len(g), rng.randint(3, 6)))
            poses = [(rng.uniform(0.2, 0.6), rng.uniform(0.0, 0.3))
                     for _ in range(rng.randint(2, 4))]
            action(b, f"a{aid}", aid, t, trs, poses, dscale=rng.uniform(0.7, 1.4),
                   hscale=rng.uniform(0.7, 1.4), succession=rng.choice([0.0, 0.05]))
            length = sum(d + h for d, h in poses)
            instances.append(inst(aid, f"a{aid}", t))
            spans.append((t, t + length))
            t += length + rng.choice([0.0, 0.0, 0.3])
            aid += 1
    add_spacers(b, spans)
    n = sum(1 for _ in b.all_elements(include_spacers=True))
    assert n > 2500
    t0 = time.perf_counter()
    report = plan_time(b, instances)
    elapsed = time.perf_counter() - t0
    b.validate()
    assert uncovered_gaps(b) == []
    assert report.stretch_s > 0
    assert elapsed < 0.5, f"planning {n} elements took {elapsed:.3f} s"


def test_float_noise_does_not_sort_an_instant_into_its_neighbour() -> None:
    # Found by hypothesis: a zero-length last pose and the next action meet at 0.2 s after
    # contraction (1.0 - 0.8 = 0.19999999999999996); a sync then moves both.
    b = BRep(SK)
    action(b, "a0", 0, 0.0, ("l_elbow_pitch",), [(1.0, 0.0), (0.0, 0.0)], dscale=[0.2, 1.0])
    c = action(b, "a1", 1, 1.0, ("l_elbow_pitch",), [(1.0, 0.0)])
    plan_time(b, [inst(0, "a0", 0.0), inst(1, "a1", 1.0)], syncs=[TimeSync(1, 0.0, 2)])
    b.validate()
    assert c[0][0].start_s == pytest.approx(0.0)


# ----- invariants ----------------------------------------------------------------------
POOL = ("l_elbow_pitch", "l_shoulder_roll", "neck_yaw", "r_shoulder_roll", "chest_pitch")

layouts = st.lists(
    st.tuples(
        st.floats(0.0, 8.0),  # script start
        st.lists(st.sampled_from(POOL), min_size=1, max_size=3, unique=True),
        st.lists(st.tuples(st.floats(0.0, 1.5), st.floats(0.0, 0.8), st.floats(0.2, 3.0),
                           st.floats(0.2, 3.0)), min_size=1, max_size=3),
        st.floats(0.0, 0.3),  # succession offset
        st.booleans(),  # one element with local_scale = False
    ),
    min_size=1, max_size=5,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts, st.booleans())
def test_random_layouts_end_disjoint_sorted_and_dense(
    spec: list[tuple[float, list[str], list[tuple[float, float, float, float]], float, bool]],
    push: bool,
) -> None:
    b = BRep(SK)
    instances, spans = [], []
    for aid, (t0, tracks, poses, succ, fix) in enumerate(spec):
        rows = action(b, f"a{aid}", aid, t0, tracks, [(d, h) for d, h, _, _ in poses],
                      dscale=[ds for _, _, ds, _ in poses], hscale=[hs for *_, hs in poses],
                      succession=succ)
        if fix:
            rows[-1][0].tags["local_scale"] = False
        instances.append(inst(aid, f"a{aid}", t0))
        spans.append((t0, t0 + sum(d + h for d, h, _, _ in poses) + succ * len(tracks)))
    add_spacers(b, spans)
    plan_time(b, instances, spacers_push=push)
    b.validate()
    assert_sorted(b)
    assert uncovered_gaps(b) == []  # every gap left is held by a spacer


@settings(max_examples=150, deadline=None)
@given(layouts, st.floats(0.0, 10.0), st.sampled_from([2, 3]))
def test_random_scaling_syncs_land_and_never_overlap(
    spec: list[tuple[float, list[str], list[tuple[float, float, float, float]], float, bool]],
    at: float, option: int,
) -> None:
    b = BRep(SK)
    instances = []
    for aid, (t0, tracks, poses, succ, _fix) in enumerate(spec):
        action(b, f"a{aid}", aid, t0, tracks, [(d, h) for d, h, _, _ in poses],
               dscale=[ds for _, _, ds, _ in poses], succession=succ)
        instances.append(inst(aid, f"a{aid}", t0))
    target = len(spec) - 1
    try:
        plan_time(b, instances, syncs=[TimeSync(target, at, 3 if option == 3 else 2)])
    except PlanError as err:
        assert "cannot be scaled" in str(err)
        return
    b.validate()
    first = min(e.start_s for e in b.elements_of_action(target))
    assert first == pytest.approx(at, abs=1e-6)
