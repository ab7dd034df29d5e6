"""Compensation, gain paths, low-gain checks of the antagonistic actuator (thesis 6.2.5-6.3).

The control law itself (eqs 6.8-6.11, 6.26-6.29) is :mod:`aer_robot.actuator`. Here: how a
DOF's external torque is estimated (:class:`Compensation`, 6.2.7: predictive ``mj_rne``,
isoangle, sampling ``mj_inverse``, passive), the space transitions interpolate in
(:class:`GainSpace`, 6.2.5), the predictive gain path (:func:`transition_gains`) and the
multiple-equilibria scan at low gains (:func:`low_gain_scan`, 6.2.6). docs/rehearsal.md
explains each choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.actuator import antagonistic_from_pd, isoangle_gains, pd_equivalent
from aer_robot.arrays import FloatArray


class Compensation(StrEnum):
    """How a DOF's external torque is estimated when its gains are set (6.2.7, 6.3.3)."""

    PREDICTIVE = "predictive"
    ISOANGLE = "isoangle"
    SAMPLING = "sampling"
    PASSIVE = "passive"


class GainSpace(StrEnum):
    """The space transitions interpolate in (6.2.5): antagonistic (kL, kH) or PD (K, set point)."""

    ANTAGONISTIC = "antagonistic"
    PD = "pd"


# ---------------------------------------------------------------------------------------
# Gain paths (6.2.5, 6.2.7, 6.3.1)
# ---------------------------------------------------------------------------------------


def transition_gains(
    progress: ArrayLike, tension_now: ArrayLike, value_start_rad: ArrayLike,
    value_end_rad: ArrayLike, tension_start: ArrayLike, tension_end: ArrayLike,
    torque_start_nm: ArrayLike, torque_end_nm: ArrayLike, theta_low_rad: ArrayLike,
    theta_high_rad: ArrayLike, *, space: GainSpace = GainSpace.ANTAGONISTIC,
    offset_rad: ArrayLike = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """The predictive gain path of one transition at progress ``p`` (6.2.7, Fig 6.15).

    The start gains are the isoangle point of (start angle, start tension, external torque
    at the start); the end gains that of the end. The gains move on the straight line
    between them, ``g = g0 + (g1 - g0) p`` in (kL, kH) space (``space=ANTAGONISTIC``) or in
    (K, set point) space (``space=PD``). With constant tension the antagonistic line has
    slope -1 (eq 6.37); with a tension change it runs from the start to the end tension and
    warps the envelope (6.3.1, Fig 6.17). Inside [0, 1] the line's tension equals the plan's;
    outside (overshooting or anticipating curves) the set point keeps moving along the line
    while the tension is the plan's ``tension_now`` (the BRep clips tension progress to
    [0, 1]). An offset curve on the value (``offset_rad``) shifts the set point by the same
    angle. Returns (kL, kH) in N.m/rad, kL + kH = ``tension_now``, both >= 0.
    """
    p = np.asarray(progress, dtype=np.float64)
    t_now = np.asarray(tension_now, dtype=np.float64)
    lo = np.asarray(theta_low_rad, dtype=np.float64)
    hi = np.asarray(theta_high_rad, dtype=np.float64)
    span = hi - lo
    kl0, kh0 = isoangle_gains(value_start_rad, tension_start, lo, hi, torque_start_nm)
    kl1, kh1 = isoangle_gains(value_end_rad, tension_end, lo, hi, torque_end_nm)
    if space == GainSpace.ANTAGONISTIC:
        kh_line = kh0 + (kh1 - kh0) * p
        t_line = (kl0 + kh0) + ((kl1 + kh1) - (kl0 + kh0)) * p
        with np.errstate(invalid="ignore", divide="ignore"):
            fraction = np.where(t_line > 0, kh_line / t_line, 0.0)
        setpoint = lo + fraction * span
    else:
        # at zero tension a set point is arbitrary: the line starts (ends) at the planned angle
        k0, sp0 = pd_equivalent(kl0, kh0, lo, hi)
        k1, sp1 = pd_equivalent(kl1, kh1, lo, hi)
        sp0 = np.where(k0 > 0, sp0, np.asarray(value_start_rad))
        sp1 = np.where(k1 > 0, sp1, np.asarray(value_end_rad))
        setpoint = sp0 + (sp1 - sp0) * p
    setpoint = setpoint + np.asarray(offset_rad)
    return antagonistic_from_pd(t_now, setpoint, lo, hi)


# ---------------------------------------------------------------------------------------
# External torque estimates (6.2.2, 6.2.7)
# ---------------------------------------------------------------------------------------


def external_torque_rne(model: Any, data: Any, qpos: ArrayLike) -> FloatArray:
    """Gravity on every dof at configuration ``qpos`` and qdot = 0 (N.m, shape (nv,)).

    ``mj_rne`` with zero velocity and acceleration gives the generalised force that holds
    the configuration static, ``qfrc_bias``; the external torque of eq 6.10 is its negative.
    It is the right figure for joints whose subtree is free (fixed base, upper body); for
    stance legs on a floating base use :func:`external_torque_inverse`. ``data`` is a scratch
    ``MjData`` whose qpos/qvel are overwritten.
    """
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    out = np.empty(model.nv)
    mujoco.mj_rne(model, data, 0, out)
    return -out


def external_torque_inverse(model: Any, state: Any, scratch: Any, *,
                            ignore_equality: Any = None) -> FloatArray:
    """The quasi-static external torque on every dof of the simulated state (N.m, (nv,)).

    Copies ``state``'s configuration and active equality constraints into ``scratch``, sets
    qdot = qacc = 0 and runs ``mj_inverse``: ``qfrc_inverse`` is then the generalised force
    the actuators must supply to hold the pose against gravity *and* the contact and weld
    forces implied by the current penetrations (reference/mujoco.md: on a contact-settled
    state this is the stance-leg load that ``mj_rne`` misses). The external torque of
    eq 6.10 is its negative. ``ignore_equality`` (equality ids) are switched off in the
    estimate: the sticky-ground welds are a rehearsal shortcut whose reaction to the
    actuators' own torques would otherwise be fed back as "external" (an integrator that
    folds the stance, measured); the ground reaction is what the contacts carry.
    """
    scratch.qpos[:] = state.qpos
    scratch.qvel[:] = 0.0
    scratch.qacc[:] = 0.0
    scratch.eq_active[:] = state.eq_active
    if ignore_equality is not None:
        scratch.eq_active[ignore_equality] = 0
    scratch.time = state.time
    mujoco.mj_inverse(model, scratch)
    return -np.array(scratch.qfrc_inverse)


# ---------------------------------------------------------------------------------------
# Instability at low gains (6.2.6)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GravityLever:
    """Per hinge at one configuration: ``torque_nm`` = A = a . (r x m g), the gravity torque
    of the joint's subtree about its axis, and ``stiffness_nm_per_rad`` = B = dA/dq about the
    joint's own angle, a . ((a x r) x m g) (positive B pushes away from the planned angle).
    Shapes (..., n_joints)."""

    torque_nm: FloatArray
    stiffness_nm_per_rad: FloatArray


def gravity_lever(model: Any, data: Any, joint_ids: ArrayLike) -> GravityLever:
    """Subtree gravity torque and its derivative for hinges, from ``data`` after
    ``mj_kinematics`` and ``mj_comPos`` (rotating the subtree about the joint axis: the
    torque varies as A cos(phi) + B sin(phi) with phi the angle change, exact for one joint
    with the others held)."""
    jid = np.asarray(joint_ids, dtype=np.intp)
    body = model.jnt_bodyid[jid]
    axis = np.asarray(data.xaxis[jid])
    r = np.asarray(data.subtree_com[body]) - np.asarray(data.xanchor[jid])
    force = model.body_subtreemass[body][:, None] * np.asarray(model.opt.gravity)[None, :]
    return gravity_lever_from(axis, r, force)


def gravity_lever_from(axis: FloatArray, r: FloatArray, force: FloatArray) -> GravityLever:
    """A :class:`GravityLever` from joint axes (..., 3), lever arms r = subtree COM - joint
    anchor (..., 3) and subtree weights m g (..., 3), all world frame."""
    a_cross_r = np.cross(axis, r)
    torque = np.einsum("...i,...i->...", axis, np.cross(r, force))
    stiff = np.einsum("...i,...i->...", axis, np.cross(a_cross_r, force))
    return GravityLever(np.asarray(torque), np.asarray(stiff))


@dataclass(frozen=True)
class LowGainWarning:
    """A DOF at a time where low gains under gravity make the planned angle unsafe (6.2.6).

    ``kind`` is ``"unstable"`` (the net torque rises with the angle: the tension is below the
    gravity stiffness, so the joint falls away from the planned equilibrium) or
    ``"several_equilibria"`` (stable, but the net torque has other zeros within the joint
    range: a disturbance can tip it into another equilibrium).
    """

    dof: str
    time_s: float
    kind: str
    tension_nm_per_rad: float
    gravity_stiffness_nm_per_rad: float
    n_equilibria: int

    def message(self) -> str:
        if self.kind == "unstable":
            return (f"{self.dof} at {self.time_s:.2f} s: tension {self.tension_nm_per_rad:.3g} "
                    f"N.m/rad is below its gravity stiffness "
                    f"{self.gravity_stiffness_nm_per_rad:.3g} N.m/rad: the planned angle is an "
                    "unstable equilibrium (6.2.6); raise the tension")
        return (f"{self.dof} at {self.time_s:.2f} s: {self.n_equilibria} equilibria within the "
                f"joint range at tension {self.tension_nm_per_rad:.3g} N.m/rad (6.2.6); a push "
                "can tip it into another one")


def count_equilibria(
    angle_rad: FloatArray, k_low: FloatArray, k_high: FloatArray, theta_low_rad: FloatArray,
    theta_high_rad: FloatArray, external_torque_nm: FloatArray, lever: GravityLever,
    lower_rad: FloatArray, upper_rad: FloatArray, *, n_grid: int = 121,
) -> tuple[NDArray[np.int64], FloatArray]:
    """Zeros of the net torque over each joint's range, the others held (Fig 6.13).

    Net torque along the joint's own angle theta (phi = theta - planned angle)::

        f(theta) = kL (thL - theta) + kH (thH - theta) + tau_ext + A (cos phi - 1) + B sin phi

    with tau_ext the external torque at the planned angle and A, B from
    :func:`gravity_lever`. Its slope is -T - A sin phi + B cos phi <= -T + sqrt(A^2 + B^2),
    so where the tension T exceeds the gravity amplitude sqrt(A^2 + B^2) there is at most one
    zero (counted as 1 without sampling); elsewhere f is sampled at ``n_grid`` angles over
    [lower, upper] and its sign changes counted. Arrays broadcast to (..., n_joints); limits
    are (n_joints,). Returns (number of equilibria, df/dtheta at the planned angle).
    """
    shape = np.broadcast_shapes(np.shape(angle_rad), np.shape(k_low), np.shape(k_high),
                                np.shape(lever.torque_nm))
    def flat(x: ArrayLike) -> FloatArray:
        return np.broadcast_to(np.asarray(x, dtype=np.float64), shape).reshape(-1)

    kl, kh = flat(k_low), flat(k_high)
    a, b = flat(lever.torque_nm), flat(lever.stiffness_nm_per_rad)
    slope = -(kl + kh) + b
    count = np.ones(kl.size, dtype=np.int64)
    idx = np.flatnonzero(kl + kh <= np.hypot(a, b))
    if idx.size:
        grid = np.linspace(0.0, 1.0, n_grid)
        lo_r, hi_r = flat(lower_rad)[idx], flat(upper_rad)[idx]
        theta = lo_r[:, None] + (hi_r - lo_r)[:, None] * grid
        phi = theta - flat(angle_rad)[idx, None]
        f = (kl[idx, None] * (flat(theta_low_rad)[idx, None] - theta)
             + kh[idx, None] * (flat(theta_high_rad)[idx, None] - theta)
             + flat(external_torque_nm)[idx, None] + a[idx, None] * (np.cos(phi) - 1.0)
             + b[idx, None] * np.sin(phi))
        sign = np.sign(f)
        changes = np.count_nonzero(sign[:, 1:] * sign[:, :-1] < 0, axis=-1)
        exact = np.count_nonzero(f[:, 1:-1] == 0.0, axis=-1)
        count[idx] = changes + exact
    return count.reshape(shape), slope.reshape(shape)


def low_gain_scan(
    dof_names: tuple[str, ...], times_s: FloatArray, angle_rad: FloatArray, k_low: FloatArray,
    k_high: FloatArray, theta_low_rad: FloatArray, theta_high_rad: FloatArray,
    external_torque_nm: FloatArray, lever: GravityLever, lower_rad: FloatArray,
    upper_rad: FloatArray, *, checked: NDArray[np.bool_] | None = None,
) -> list[LowGainWarning]:
    """Low-gain warnings over a set of check times (arrays (n_times, n_dofs); limits and
    ``checked``, the DOFs to check, (n_dofs,)). One warning per DOF and kind: the first time
    it occurs, with the worst figures over the plan."""
    n_eq, slope = count_equilibria(angle_rad, k_low, k_high, theta_low_rad, theta_high_rad,
                                   external_torque_nm, lever, lower_rad, upper_rad)
    mask = np.ones(len(dof_names), dtype=bool) if checked is None else checked
    unstable = (slope >= 0.0) & mask
    several = (n_eq >= 2) & ~unstable & mask
    out: list[LowGainWarning] = []
    tension = k_low + k_high
    for kind, flags in (("unstable", unstable), ("several_equilibria", several)):
        for j in np.flatnonzero(flags.any(axis=0)):
            rows = np.flatnonzero(flags[:, j])
            i = int(rows[0])
            worst = int(rows[np.argmax(lever.stiffness_nm_per_rad[rows, j] - tension[rows, j])])
            out.append(LowGainWarning(
                dof=dof_names[j], time_s=float(times_s[i]), kind=kind,
                tension_nm_per_rad=float(tension[worst, j]),
                gravity_stiffness_nm_per_rad=float(lever.stiffness_nm_per_rad[worst, j]),
                n_equilibria=int(n_eq[worst, j]),
            ))
    return out


__all__ = [
    "Compensation", "GainSpace", "GravityLever", "LowGainWarning", "count_equilibria",
    "external_torque_inverse", "external_torque_rne", "gravity_lever", "gravity_lever_from",
    "low_gain_scan", "transition_gains",
]
