"""The one actuator module (aer_robot.actuator, thesis eqs 6.8-6.11, 6.26-6.29) and its users.

The planner's sampled gains, the rehearsal's gain paths and the servo register mapping all
take the law from this module; the PD set point has one defined value at zero tension.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aer_robot.actuator import (
    antagonistic_torque,
    equilibrium_setpoint,
    pd_equivalent,
    pd_torque,
)
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.mapping import JointDrive, map_to_registers
from aer_robot.sim.actuators import GainSpace, transition_gains

LO, HI = -1.2, 2.0


def test_pd_set_point_at_zero_tension_is_the_mid_set_point() -> None:
    """Eq 6.28 is 0/0 at K = 0: the set point is (thL + thH) / 2, finite, elsewhere the
    formula; the torque is the antagonistic one either way (zero springs, only damping)."""
    k, sp = pd_equivalent([0.0, 1.0, 0.0], [0.0, 3.0, 2.0], LO, HI)
    assert k.tolist() == [0.0, 4.0, 2.0]
    assert sp.tolist() == pytest.approx([0.5 * (LO + HI), (1.0 * LO + 3.0 * HI) / 4.0, HI])
    assert np.all(np.isfinite(sp))
    for q, qd in ((0.3, 0.0), (-1.0, 2.0)):
        assert float(pd_torque(q, qd, k[0], sp[0], 0.5)) == pytest.approx(
            float(antagonistic_torque(q, qd, 0.0, 0.0, 0.5, LO, HI)))


def test_zero_tension_in_every_layer() -> None:
    """At zero tension: the servo goal is the mid set point's pulse (never NaN), and the
    rehearsal's PD-space gain path starts at the planned angle."""
    _, _, k, sp = equilibrium_setpoint(0.7, 0.0, LO, HI, 0.0)
    assert float(k) == 0.0 and float(sp) == pytest.approx(0.4)
    xm = servo_model("XM430-W350")
    regs = map_to_registers([[0.7]], [[0.0]], [[0.0]],
                            [JointDrive(model=xm, layout=servo_layout(xm))], [LO], [HI])
    assert regs.goal[0, 0] == round(2048 + 0.4 * 4096 / (2 * math.pi))
    assert regs.p_gain[0, 0] == 0
    # start tension 0, end 10: at p = 0 the tension is 0; just after, the set point is near
    # the planned start angle 0.7 (not the mid set point 0.4)
    kl, kh = transition_gains([0.0, 1e-6], [0.0, 1e-5], 0.7, 1.5, 0.0, 10.0, 0.0, 0.0, LO, HI,
                              space=GainSpace.PD)
    assert float(kl[0] + kh[0]) == 0.0
    _, sp_path = pd_equivalent(kl[1], kh[1], LO, HI)
    assert float(sp_path) == pytest.approx(0.7, abs=1e-5)
