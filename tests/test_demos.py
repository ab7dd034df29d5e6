"""The thesis's showcase performances as demo scenes (docs/demos.md, issue 7).

Each demo is a scene in configs/scenes, rehearsed dynamically on aer_humanoid; every test
asserts the effect the demo exists to show, measured in the simulated motion (or in the
plan where the effect is purely planned), and that the rehearsal validates. The tension
demos (go_left_*, wave_tension, shove_*) are measured with the servos in current mode:
in position mode the servos' back-EMF damping (0.85 N.m.s/rad on an XM430) overdamps every
loose joint, so a loose arm lags but cannot overshoot or sway (docs/demos.md).
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np
import pytest

from aer_robot.brep import BRep, TransitionElement
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate

ROBOT = "aer_humanoid"
_PLANS: dict[tuple[str, tuple[str, ...]], BRep] = {}
_RUNS: dict[tuple[str, tuple[str, ...], str, str], Rehearsal] = {}


@pytest.fixture(scope="module", autouse=True)
def _free_rehearsals() -> Iterator[None]:
    """The rehearsals are shared between this module's tests and dropped after it."""
    yield
    _PLANS.clear()
    _RUNS.clear()


def plan(scene: str, sketches: tuple[str, ...] = ()) -> BRep:
    key = (scene, sketches)
    if key not in _PLANS:
        _PLANS[key] = Planner().plan(load_scene(scene, sketches=list(sketches)))
    return _PLANS[key]


def performed(scene: str, sketches: tuple[str, ...] = (), *, mode: str = "dynamic",
              servo_mode: str = "position") -> Rehearsal:
    key = (scene, sketches, mode, servo_mode)
    if key not in _RUNS:
        _RUNS[key] = rehearse(plan(scene, sketches), ROBOT, mode, servo_mode=servo_mode)
    return _RUNS[key]


def q(r: Rehearsal, dof: str) -> np.ndarray:
    return r.q_rad[:, r.dof_names.index(dof)]


def element(b: BRep, dof: str, label: object) -> TransitionElement:
    return next(e for e in b.tracks[dof] if e.label == label)


def progress(b: BRep, r: Rehearsal, e: TransitionElement) -> np.ndarray:
    """The simulated joint's progress through the planned move of ``e`` (0 start, 1 end)."""
    q0 = b.start_value(e)
    assert e.value is not None and abs(e.value - q0) > 1e-9
    return (q(r, e.track) - q0) / (e.value - q0)


def first_time(r: Rehearsal, mask: np.ndarray) -> float:
    idx = np.flatnonzero(mask)
    return float(r.t_s[idx[0]]) if idx.size else float("nan")


# ---------------------------------------------------------------------------------------
# Every demo validates on the robot
# ---------------------------------------------------------------------------------------

DEMOS = [
    ("greeting_friend", ()), ("greeting_friend", ("old_man",)),
    ("greeting_friend", ("energetic",)), ("greeting_friend", ("dejected",)),
    ("twist", ()), ("twist_crescendo", ()), ("twist_shy", ()), ("twist_twitch", ()),
    ("go_left_police", ()), ("go_left_flamboyant", ()), ("wave", ()), ("wave_tension", ()),
    ("shove_loose", ()), ("shove_braced", ()),
    ("bow_stiff", ()), ("bow_succession", ()),
    ("twist_4_4", ()), ("twist_3_3", ()),
]
#: the tension demos are shown with current-mode servos; they validate in both modes
CURRENT_MODE = {"go_left_police", "go_left_flamboyant", "wave", "wave_tension",
                "shove_loose", "shove_braced"}
VALIDATIONS = [(s, k, "position") for s, k in DEMOS] + [
    (s, k, "current") for s, k in DEMOS if s in CURRENT_MODE]


@pytest.mark.parametrize(("scene", "sketches", "servo_mode"), VALIDATIONS,
                         ids=["-".join([s, *k, m]) for s, k, m in VALIDATIONS])
def test_demo_validates(scene: str, sketches: tuple[str, ...], servo_mode: str) -> None:
    b = plan(scene, sketches)
    assert 3.0 <= b.duration_s <= 22.0
    assert not [w for w in b.warnings if "clamped" in w or "lacks" in w], b.warnings
    report = validate(performed(scene, sketches, servo_mode=servo_mode))
    assert report.validated, report.summary()


# ---------------------------------------------------------------------------------------
# 2. Greeting a friend under the old man, energetic and dejected sketches (9.3)
# ---------------------------------------------------------------------------------------

ARM = ("r_shoulder_roll", "r_shoulder_pitch", "r_shoulder_yaw", "r_elbow_pitch")


def _arm_moves(b: BRep, min_move: float = 0.5) -> list[tuple[str, object]]:
    return [(j, e.label) for j in ("r_shoulder_roll", "r_shoulder_pitch") for e in b.tracks[j]
            if e.value is not None and abs(e.value - b.start_value(e)) >= min_move]


def _time_to(b: BRep, r: Rehearsal, moves: list[tuple[str, object]], frac: float
             ) -> dict[object, float]:
    """Seconds from each move's planned start until the simulated joint is ``frac`` of the
    way there."""
    out = {}
    for j, lab in moves:
        e = element(b, j, lab)
        out[lab] = first_time(r, (r.t_s >= e.start_s) & (progress(b, r, e) >= frac)) - e.start_s
    return out


def test_old_man_slower_and_smaller_than_energetic_by_the_sketch_factors() -> None:
    base, old, energetic = (plan("greeting_friend", s) for s in ((), ("old_man",),
                                                                    ("energetic",)))
    # planned: every transition scaled by the sketch's SetDuration factor
    for sketch, factor in ((old, 1.8), (energetic, 0.8)):
        for dof in ARM:
            for e0 in base.tracks[dof]:
                assert element(sketch, dof, e0.label).duration_s == pytest.approx(
                    factor * e0.duration_s, rel=1e-9)
    # performed timing: time to half-way of the big shoulder moves, against the base
    r0 = performed("greeting_friend")
    moves = _arm_moves(base)
    t0 = _time_to(base, r0, moves, 0.5)
    ratios = {}
    for sketches in (("old_man",), ("energetic",)):
        t = _time_to(plan("greeting_friend", sketches), performed("greeting_friend", sketches),
                     moves, 0.5)
        ratios[sketches[0]] = float(np.nanmedian([t[k] / t0[k] for k in t0]))
    assert 1.8 * 0.75 < ratios["old_man"] < 1.8 * 1.25
    assert 0.8 * 0.75 < ratios["energetic"] < 0.8 * 1.25
    # performed extent: the arm joints' simulated ranges scale by VaryExtent's factor
    for sketches, factor in ((("old_man",), 0.8), (("energetic",), 1.3)):
        r = performed("greeting_friend", sketches)
        for dof in ARM:
            assert np.ptp(q(r, dof)) / np.ptp(q(r0, dof)) == pytest.approx(factor, abs=0.05)


def test_dejected_moves_start_slow_and_end_fast() -> None:
    """Table 9.5 warps the envelope by tension, not by curves: the shoulders' tension falls
    (400 -> 100 thesis units) during each move, so the arm reaches half-way late in the
    move; at the base's constant tension it gets there much earlier."""
    base, dejected = plan("greeting_friend"), plan("greeting_friend", ("dejected",))
    moves = _arm_moves(base)
    for dof in ("r_shoulder_roll", "r_shoulder_pitch"):
        for e in dejected.tracks[dof]:
            assert e.start_tension is not None and e.end_tension is not None
            assert e.start_tension == pytest.approx(4 * e.end_tension)
            assert e.curve == element(base, dof, e.label).curve  # no curve edit

    def half_fraction(b: BRep, r: Rehearsal) -> float:
        t = _time_to(b, r, moves, 0.5)
        return float(np.median([t[lab] / element(b, j, lab).duration_s for j, lab in moves]))

    f_base = half_fraction(base, performed("greeting_friend"))
    f_dejected = half_fraction(dejected, performed("greeting_friend", ("dejected",)))
    assert f_dejected > f_base + 0.12
    assert f_dejected > 0.8


# ---------------------------------------------------------------------------------------
# 3. The twist dance: crescendo, shy bob, twitch (5.7.2)
# ---------------------------------------------------------------------------------------

TWIST = ("abdomen_yaw", "neck_yaw", "chest_roll", "l_shoulder_pitch", "r_shoulder_pitch",
         "l_shoulder_roll", "r_shoulder_roll", "l_elbow_pitch", "r_elbow_pitch")


def _dance_window(b: BRep) -> tuple[float, float]:
    starts = [e.start_s for e in b.all_elements() if e.label.action.startswith("tw")
              and e.label.action[2:].isdigit()]
    ends = [e.end_s for e in b.all_elements() if e.label.action.startswith("tw")
            and e.label.action[2:].isdigit()]
    return min(starts), max(ends)


def _twist_range(scene: str) -> float:
    r = performed(scene)
    t0, t1 = _dance_window(plan(scene))
    m = (r.t_s >= t0) & (r.t_s <= t1)
    return float(sum(np.ptp(q(r, j)[m]) for j in TWIST))


def test_twist_ranges_crescendo_base_shy_bob_twitch() -> None:
    ranges = {s: _twist_range(s) for s in ("twist_crescendo", "twist", "twist_shy",
                                           "twist_twitch")}
    assert (ranges["twist_crescendo"] > 1.5 * ranges["twist"] > 1.5 * ranges["twist_shy"]
            > 1.5 * 1.2 * ranges["twist_twitch"]), ranges
    # the crescendo builds repetition by repetition
    r, b = performed("twist_crescendo"), plan("twist_crescendo")
    per_rep = []
    for name in ("tw1", "tw2", "tw3"):
        els = [e for e in b.tracks["abdomen_yaw"] if e.label.action == name]
        m = (r.t_s >= els[0].start_s) & (r.t_s <= els[-1].end_s)
        per_rep.append(np.ptp(q(r, "abdomen_yaw")[m]))
    assert per_rep[0] < per_rep[1] < per_rep[2]
    assert per_rep[2] > 1.3 * per_rep[0]


def test_twitch_keeps_the_dance_timing_at_a_tiny_size() -> None:
    base, twitch = plan("twist"), plan("twist_twitch")
    for j in TWIST:
        assert [e.duration_s for e in twitch.tracks[j]] == pytest.approx(
            [e.duration_s for e in base.tracks[j]])
    assert twitch.duration_s == pytest.approx(base.duration_s, abs=0.3)
    r0, r1 = performed("twist"), performed("twist_twitch")
    assert np.ptp(q(r1, "abdomen_yaw")) < 0.25 * np.ptp(q(r0, "abdomen_yaw"))
    # still a twist: the lower trunk swings through as many reversals as the dance
    def reversals(r: Rehearsal) -> int:
        v = np.diff(q(r, "abdomen_yaw"))
        v = v[np.abs(v) > 1e-5]
        return int(np.count_nonzero(np.diff(np.sign(v)) != 0))
    assert reversals(r1) >= reversals(r0) - 1


# ---------------------------------------------------------------------------------------
# 4. "You should go left": police officer vs flamboyant character; a varying-tension wave
# ---------------------------------------------------------------------------------------


def settling(b: BRep, r: Rehearsal, min_move: float = 0.3) -> tuple[float, int]:
    """Over every planned move of at least ``min_move`` rad: the largest overshoot past the
    target (rad) and the number of zero crossings of the tracking error, from the planned
    arrival until the joint's next move."""
    worst, crossings = 0.0, 0
    for j, els in b.tracks.items():
        if j not in r.dof_names:
            continue
        for i, e in enumerate(els):
            q0 = b.start_value(e)
            if e.value is None or abs(e.value - q0) < min_move:
                continue
            t_next = els[i + 1].start_s if i + 1 < len(els) else float(r.t_s[-1])
            m = (r.t_s >= e.start_s + e.duration_s) & (r.t_s <= t_next)
            if not m.any():
                continue
            err = (q(r, j)[m] - e.value) * np.sign(e.value - q0)
            worst = max(worst, float(err.max()))
            sig = err[np.abs(err) > 0.01]
            crossings += int(np.count_nonzero(np.diff(np.sign(sig)) != 0))
    return worst, crossings


def test_go_left_same_angles_only_the_tension_differs() -> None:
    police, loose = plan("go_left_police"), plan("go_left_flamboyant")
    t = np.linspace(0.0, police.duration_s, 400)
    a, b = police.sample(t), loose.sample(t)
    assert police.duration_s == pytest.approx(loose.duration_s)
    np.testing.assert_allclose(a.value, b.value, atol=1e-12)
    moved = [police.skeleton.dof_names.index(j) for j, els in police.tracks.items()
             if els and j in police.skeleton.dof_names]
    ratio = a.tension[:, moved] / b.tension[:, moved]
    assert ratio.min() > 2.0 and np.median(ratio) > 5.0


def test_go_left_loose_character_overshoots_and_sways_police_tracks_closely() -> None:
    results = {}
    for s in ("go_left_police", "go_left_flamboyant"):
        b, r = plan(s), performed(s, servo_mode="current")
        moved = [r.dof_names.index(j) for j, els in b.tracks.items() if els and j in r.dof_names]
        err = r.q_rad[:, moved] - r.q_plan_rad[:, moved]
        results[s] = (*settling(b, r), float(np.sqrt((err ** 2).mean(axis=0)).max()))
    overshoot_p, crossings_p, rms_p = results["go_left_police"]
    overshoot_f, crossings_f, rms_f = results["go_left_flamboyant"]
    assert overshoot_p < 0.02 and crossings_p == 0 and rms_p < 0.05
    assert overshoot_f > 0.1 and crossings_f >= 4 and rms_f > 4 * rms_p


def test_wave_with_varying_tension_moves_the_hand_and_collar_passively() -> None:
    """6.4.1: the loose wrist lets the hand sway further than its planned motion and force
    transference moves the (planned still) collar bone; at the default tension neither."""
    b0, b1 = plan("wave"), plan("wave_tension")
    r0, r1 = performed("wave", servo_mode="current"), performed("wave_tension",
                                                                 servo_mode="current")
    planned_hand = np.ptp(r1.q_plan_rad[:, r1.dof_names.index("r_wrist_roll")])
    assert np.ptp(q(r1, "r_wrist_roll")) > 1.1 * planned_hand > 1.1 * np.ptp(
        q(r0, "r_wrist_roll"))
    assert np.ptp(r1.q_plan_rad[:, r1.dof_names.index("r_collar_roll")]) < 1e-9
    assert np.ptp(q(r1, "r_collar_roll")) > max(0.02, 8 * np.ptp(q(r0, "r_collar_roll")))
    assert settling(b1, r1)[0] > settling(b0, r0)[0] + 0.05


# ---------------------------------------------------------------------------------------
# 6. A shove against a loose and a braced character (6.3.4, 6.4.3)
# ---------------------------------------------------------------------------------------


def head_excursion_m(r: Rehearsal, t0: float, t1: float) -> tuple[float, float]:
    """The head's largest displacement over [t0, t1] from where it was at t0: in the world,
    and relative to the pelvis (the body's own deflection, without the legs' give)."""
    m = r.model
    d = mujoco.MjData(m)
    site, pelvis = m.site("head_gaze").id, m.body("pelvis").id
    head, rel = [], []
    for f in np.flatnonzero((r.frame_t_s >= t0) & (r.frame_t_s <= t1)):
        d.qpos[:] = r.frame_qpos[f]
        mujoco.mj_kinematics(m, d)
        head.append(np.array(d.site_xpos[site]))
        rel.append(head[-1] - d.xpos[pelvis])
    h, b = np.array(head), np.array(rel)
    return (float(np.max(np.linalg.norm(h - h[0], axis=1))),
            float(np.max(np.linalg.norm(b - b[0], axis=1))))


def test_shove_deflects_the_loose_character_several_times_more() -> None:
    shoves = {s: plan(s).meta["shoves"] for s in ("shove_loose", "shove_braced")}
    assert shoves["shove_loose"] == shoves["shove_braced"]  # the same push
    (shove,) = shoves["shove_loose"]
    t0, t1 = shove["start_s"] - 0.02, shove["start_s"] + 1.5
    world, body = {}, {}
    for servo_mode in ("current", "position"):
        for s in ("shove_loose", "shove_braced"):
            r = performed(s, servo_mode=servo_mode)
            world[s, servo_mode], body[s, servo_mode] = head_excursion_m(r, t0, t1)
            fall = next(c for c in validate(r).checks if c.name == "fall")
            assert fall.ok, fall.message  # both stay standing
    assert body["shove_loose", "current"] > 4.0 * body["shove_braced", "current"]
    assert world["shove_loose", "current"] > 2.5 * world["shove_braced", "current"]
    assert body["shove_braced", "current"] > 2e-3  # the braced one moves too, less
    # with the servos' back-EMF damping the difference shrinks, but stays
    assert body["shove_loose", "position"] > 2.5 * body["shove_braced", "position"]


# ---------------------------------------------------------------------------------------
# 7. A bow and gesture with and without succession (8.2.1, Fig 8.1)
# ---------------------------------------------------------------------------------------


def bow_onsets(b: BRep, r: Rehearsal, pose: int, min_move: float = 0.28,
               frac: float = 0.2) -> dict[str, float]:
    """When each joint of the bow's pose really starts to move: the first time, after it
    came closest to its start value, that the simulated joint is ``frac`` further along."""
    out = {}
    for j, els in b.tracks.items():
        if j not in r.dof_names:
            continue
        for i, e in enumerate(els):
            if (e.label.action != "bow_gesture" or e.label.pose != pose or e.value is None
                    or abs(e.value - b.start_value(e)) < min_move):
                continue
            p = progress(b, r, e)
            t_from = els[i - 1].start_s + els[i - 1].duration_s if i else 0.0
            w = np.flatnonzero((r.t_s >= t_from) & (r.t_s <= e.start_s + e.duration_s))
            i_min = w[np.argmin(p[w])]
            after = np.arange(p.size) >= i_min
            out[j] = first_time(r, after & (p >= p[i_min] + frac))
    return out


@pytest.mark.parametrize(("pose", "offset_s"), [(0, 0.2), (1, 0.3)])
def test_succession_staggers_joint_onsets_along_the_hierarchy(pose: int,
                                                              offset_s: float) -> None:
    sk = plan("bow_stiff").skeleton
    stiff = bow_onsets(plan("bow_stiff"), performed("bow_stiff"), pose)
    flowing = bow_onsets(plan("bow_succession"), performed("bow_succession"), pose)
    assert set(stiff) == set(flowing) and len(stiff) >= 4
    d0 = min(sk.dof_depth(j) for j in stiff)
    assert max(stiff.values()) - min(stiff.values()) < 0.3  # together, give or take lag
    for j in stiff:
        k = sk.dof_depth(j) - d0
        assert flowing[j] - stiff[j] == pytest.approx(k * offset_s, abs=0.08), j
    spread = max(flowing.values()) - min(flowing.values())
    assert spread > 3 * offset_s


# ---------------------------------------------------------------------------------------
# 8. The twist to a slow 4/4 and a faster 3/3 rhythm (8.3, SetRhythm)
# ---------------------------------------------------------------------------------------


def _beats(b: BRep, prefix: str, beat_s: float) -> list[float]:
    return sorted({round(e.start_s / beat_s, 6) for e in b.all_elements()
                   if e.label.action.startswith(prefix)})


@pytest.mark.parametrize(("scene", "bpm"), [("twist_4_4", 80), ("twist_3_3", 120)])
def test_rhythm_puts_every_pose_on_the_beat(scene: str, bpm: float) -> None:
    b = plan(scene)
    beat = 60.0 / bpm
    for prefix in ("hips", "arms", "tick"):
        for x in _beats(b, prefix, beat):
            assert x == pytest.approx(round(x), abs=1e-6), (prefix, x)
    hips = _beats(b, "hips", beat)
    assert len(hips) >= 8 and np.all(np.diff(hips) == pytest.approx(1.0))  # every beat
    # the simulated lower trunk reverses on the beat
    r = performed(scene)
    m = (r.t_s > hips[0] * beat) & (r.t_s < (hips[-1] + 1) * beat)
    yaw = q(r, "abdomen_yaw")[m]
    turns = np.flatnonzero(np.diff(np.sign(np.diff(yaw))) != 0)
    turns = turns[np.concatenate([[True], np.diff(turns) > 5])]
    assert np.median(np.diff(r.t_s[m][turns])) == pytest.approx(beat, rel=0.1)


def test_three_three_uses_the_upper_body_only_on_beat_three() -> None:
    slow, fast = plan("twist_4_4"), plan("twist_3_3")
    arms_44 = _beats(slow, "arms", 60 / 80)
    assert np.all(np.diff(arms_44) == pytest.approx(1.0))  # 4/4: every beat
    beat = 60 / 120
    first = _beats(fast, "hips", beat)[0]  # the first measure's beat 1
    arms = np.array(_beats(fast, "arms", beat)) - first
    ticks = np.array(_beats(fast, "tick", beat)) - first
    assert len(arms) >= 4 and set(np.mod(arms, 3)) == {2.0}
    assert set(np.mod(ticks, 3)) == {0.0, 1.0, 2.0}  # elbow on 1, head on 2, head back on 3
    elbow = [e for e in fast.tracks["l_elbow_pitch"] if e.label.action.startswith("tick")]
    assert {round((e.start_s / beat - first) % 3) for e in elbow} == {0, 1}
    # the same actions, warped: a fast-start envelope on the upper body in 3/3 only
    arm_curves = {e.curve for e in fast.tracks["l_shoulder_pitch"]
                  if e.label.action.startswith("arms")}
    base_curves = {e.curve for e in slow.tracks["l_shoulder_pitch"]
                   if e.label.action.startswith("arms")}
    assert len(arm_curves) == 1 and arm_curves != base_curves
