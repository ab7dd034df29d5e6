"""``aer robot check``: a robot config checked against its model (thesis 7.5: rehearse on a body
that is what the config says).

Each problem is one line naming what is wrong and its fix: the config or model does not load,
a site the project expects is missing, a role the shipped scenes use has no joint. The picture
sheet (``--sheet``) is not implemented yet and says so.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from aer_robot.errors import AerError, InputError, SourceLocation
from sim.robot_import.roles import SITES, roles, substituted_thesis_dofs


def check_robot(robot: str, *, sheet: Path | None = None) -> list[str]:
    """The problems of a robot config, each with its fix (empty: none found)."""
    from sim.models import load_robot_model

    if sheet is not None:
        raise InputError(SourceLocation("--sheet"), "a picture sheet request",
                         "no --sheet: the picture sheet is not implemented yet")
    try:
        rm = load_robot_model(robot)
    except AerError as exc:
        return [f"{robot}: does not load: {exc} (fix the line named, or re-run aer robot "
                "import)"]
    problems: list[str] = []
    m = rm.model
    for site in SITES:
        if site == "torso":
            continue
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            problems.append(f"{robot}: no site {site!r}: add a [[site]] name = \"{site}\" "
                            "body = ... pos = [...] (docs/formats.md)")
    present = set(rm.joint_names) & set(roles())
    _, unserved = substituted_thesis_dofs(present)
    if unserved:
        problems.append(f"{robot}: roles without a joint or a substitute: "
                        f"{', '.join(unserved)} (scenes' entries for them are not performed)")
    return problems


__all__ = ["check_robot"]
