"""The coverage floor (issue 12.6) and entries at 0 rad of joints a robot lacks (issue 13.4):
within a pose the robot performs, such an entry is what its body already does, so it does
not count as missing; a pose of nothing but them still does."""

from __future__ import annotations

import pytest

from aer_robot.errors import InputError
from aer_robot.planning import plan_scene


def test_the_loose_shove_plans_on_the_robot_without_torso_joints() -> None:
    """stand_relaxed holds abdomen, chest, neck and collars at 0 beside the arms' values:
    aer_small20 (none of those joints) performs the scene; the warning still names them."""
    brep = plan_scene("shove_loose", [], [], "aer_small20")
    assert brep.meta["shoves"] and brep.duration_s > 3.0
    (warning,) = [w for w in brep.warnings if "stand_relaxed controls" in w]
    for dof in ("abdomen_pitch", "chest_roll", "l_collar_roll"):
        assert dof in warning
    assert "abdomen_pitch" not in brep.tracks


def test_a_pose_of_only_lacking_joints_still_counts_missing() -> None:
    """recoil_startle's only DOF entry returns abdomen_pitch to 0 in a pose of its own:
    nothing of that pose is performed, so the scene is still refused (test_robot_import_
    synthetic has the CLI's exit 2)."""
    with pytest.raises(InputError, match="0 of 1 DOF entries"):
        plan_scene("recoil_startle", [], [], "aer_small20")
