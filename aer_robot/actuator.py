"""The antagonistic actuator and its PD equivalent (thesis 6.2.2-6.2.5: eqs 6.8-6.11, 6.26-6.29).

The one home of the control law shared by the planner (``BRep.sample``'s gains), the
rehearsal (:mod:`aer_robot.sim.actuators`) and the servo register mapping
(:mod:`aer_robot.hardware.mapping`).
Pure numpy, vectorised, arrays broadcast. At zero tension the PD set point is undefined;
:func:`pd_equivalent` defines it as the mid set point (docs/thesis-deviations.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from aer_robot.arrays import FloatArray


def antagonistic_torque(
    q_rad: ArrayLike, qdot_rad_s: ArrayLike, k_low: ArrayLike, k_high: ArrayLike,
    k_damping: ArrayLike, theta_low_rad: ArrayLike, theta_high_rad: ArrayLike,
) -> FloatArray:
    """Eq 6.8: tau = kL (thL - q) + kH (thH - q) - kd qdot (N.m); arrays broadcast."""
    q = np.asarray(q_rad, dtype=np.float64)
    return np.asarray(
        np.asarray(k_low) * (np.asarray(theta_low_rad) - q)
        + np.asarray(k_high) * (np.asarray(theta_high_rad) - q)
        - np.asarray(k_damping) * np.asarray(qdot_rad_s),
        dtype=np.float64,
    )


def isoangle_gains(
    value_rad: ArrayLike, tension: ArrayLike, theta_low_rad: ArrayLike,
    theta_high_rad: ArrayLike, external_torque_nm: ArrayLike = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Spring gains (kL, kH) with kL + kH = T whose equilibrium is ``value_rad`` (eqs 6.9-6.11).

    At equilibrium kL (thL - v) + kH (thH - v) + tau_ext = 0 (eq 6.10); with kL = T - kH this
    gives kH = (T (v - thL) - tau_ext) / (thH - thL), a point on the isoangle line (6.11).
    Gains are clipped at zero (a spring cannot push): requests outside the reachable range
    saturate. ``BRep.sample`` evaluates the same formula in place (no external torque).
    """
    v = np.asarray(value_rad, dtype=np.float64)
    big_t = np.asarray(tension, dtype=np.float64)
    lo = np.asarray(theta_low_rad, dtype=np.float64)
    hi = np.asarray(theta_high_rad, dtype=np.float64)
    k_high = np.clip((big_t * (v - lo) - np.asarray(external_torque_nm)) / (hi - lo), 0.0, big_t)
    return big_t - k_high, k_high


def pd_torque(q_rad: ArrayLike, qdot_rad_s: ArrayLike, stiffness: ArrayLike,
              setpoint_rad: ArrayLike, k_damping: ArrayLike) -> FloatArray:
    """Eq 6.5: tau = ks (theta_desired - q) - kd qdot (N.m); arrays broadcast."""
    return np.asarray(
        np.asarray(stiffness) * (np.asarray(setpoint_rad) - np.asarray(q_rad))
        - np.asarray(k_damping) * np.asarray(qdot_rad_s),
        dtype=np.float64,
    )


def pd_equivalent(k_low: ArrayLike, k_high: ArrayLike, theta_low_rad: ArrayLike,
                  theta_high_rad: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(K, set point) of the PD law equal to the antagonistic one (eqs 6.26, 6.28).

    K = kL + kH (N.m/rad), set point (kL thL + kH thH) / K (rad). Where K = 0 the torque is
    zero whatever the set point and eq 6.28 is 0/0; the set point is then the mid set point
    (thL + thH) / 2, the limit of both springs relaxing together (kL = kH -> 0): finite,
    between the set points, so a servo goal register can always be written.
    """
    kl = np.asarray(k_low, dtype=np.float64)
    kh = np.asarray(k_high, dtype=np.float64)
    lo = np.asarray(theta_low_rad, dtype=np.float64)
    hi = np.asarray(theta_high_rad, dtype=np.float64)
    stiffness = kl + kh
    with np.errstate(invalid="ignore", divide="ignore"):
        sp = np.where(stiffness > 0, (kl * lo + kh * hi) / stiffness, 0.5 * (lo + hi))
    return stiffness, np.asarray(sp, dtype=np.float64)


def antagonistic_from_pd(stiffness: ArrayLike, setpoint_rad: ArrayLike, theta_low_rad: ArrayLike,
                         theta_high_rad: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The inverse of :func:`pd_equivalent`: kH = K (set point - thL) / (thH - thL),
    kL = K - kH, clipped so both springs only pull (a set point beyond thL/thH saturates)."""
    k = np.asarray(stiffness, dtype=np.float64)
    lo = np.asarray(theta_low_rad, dtype=np.float64)
    hi = np.asarray(theta_high_rad, dtype=np.float64)
    k_high = np.clip(k * (np.asarray(setpoint_rad) - lo) / (hi - lo), 0.0, k)
    return k - k_high, np.asarray(k_high, dtype=np.float64)


def equilibrium_angle_pd(stiffness: float, setpoint_rad: float, external_torque_nm: float) -> float:
    """Eq 6.29 with a constant external torque: theta = set point + F / K (rad)."""
    return setpoint_rad + external_torque_nm / stiffness


def equilibrium_setpoint(value_rad: ArrayLike, tension: ArrayLike, theta_low_rad: ArrayLike,
                         theta_high_rad: ArrayLike, external_torque_nm: ArrayLike = 0.0
                         ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Equilibrium-point control (6.2.2): gains on the isoangle line of ``value_rad`` under
    ``external_torque_nm`` (eq 6.11), and their PD equivalent. Returns (kL, kH, K, set
    point); the set point is ``value - tau_ext / K`` unless the gains saturate."""
    kl, kh = isoangle_gains(value_rad, tension, theta_low_rad, theta_high_rad,
                            external_torque_nm)
    stiffness, sp = pd_equivalent(kl, kh, theta_low_rad, theta_high_rad)
    return kl, kh, stiffness, sp


__all__ = [
    "antagonistic_from_pd", "antagonistic_torque", "equilibrium_angle_pd",
    "equilibrium_setpoint", "isoangle_gains", "pd_equivalent", "pd_torque",
]
