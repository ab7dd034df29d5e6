"""The kinematic balance controller (5.3) running in the dynamic rehearsal (7.5): the
centre of mass follows the plan's balance signals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import balance_controllers
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate


def test_com_follows_the_balance_signal(tmp_path: Path) -> None:
    scene = tmp_path / "lean.scene"
    scene.write_text("robot aer_humanoid\ntrack t\n  0 lean_left\n")
    brep = plan_scene(str(scene), [], [], None)
    ctl = balance_controllers(brep, "aer_humanoid")
    assert len(ctl) == 1
    with_ctl = rehearse(brep, "aer_humanoid", "dynamic", controllers=ctl, progress=False)
    without = rehearse(brep, "aer_humanoid", "dynamic", progress=False)
    hold = (with_ctl.frame_t_s > 1.1) & (with_ctl.frame_t_s < 1.5)  # balance_y_m = 0.02 held
    y0 = with_ctl.com_m[0, 1]
    got = with_ctl.com_m[hold, 1] - y0
    assert np.all(np.abs(got - 0.02) < 0.005), got  # within 5 mm of the request
    free = without.com_m[hold, 1] - without.com_m[0, 1]
    assert np.mean(np.abs(got - 0.02)) < np.mean(np.abs(free - 0.02))
    assert validate(with_ctl).validated
    assert balance_controllers(brep, "aer_humanoid", "kinematic") == []
