"""Shape-solver properties (thesis 5.2-5.6, 7.3.3 Table 7.8, 9.1-9.3) and the vocabulary of
the body shape solver's low-level parameters; importing this module registers them.

They are data for M2 of the Movement Property Integrator (7.4.2): they merge into a pose's
shape data store and the plugged-in body shape solver (``aer_robot.sim.shape``, an
``aer_robot.mpi.ShapeSolver``) solves the pose and writes SetDOFValue properties back;
without a solver the planner reports them as not applied. Modules: :mod:`.shape_keys` (the
vocabulary), :mod:`.shape_sets` (shape-set calls, the target frames, the solver's
properties), :mod:`.shape_edits` (CreateRecoil, VaryReachExtent).
"""

from __future__ import annotations

#
# ==================  =========================================================================
# property            what
# ==================  =========================================================================
# SetReach            a shape set with a world point as a wrist target: 9.2's
#                     ``SetReach beautyLine -.5 -.3 -.9 .8`` (alias SetReachShape, Table 7.8)
# SetPosture          a posture shape set with an intensity (and optionally a point to react
#                     to), a posture file, or low-level parameters ``Key value ...``
# SetCharShapeParam   the character sketch's default posture (Tables 9.1-9.6), blended with each
#                     action's shape data by Table 5.5 and eqs 5.7-5.10
# AdjustBalance       the balance point: COM projection offset from the support centre (5.3)
# CreateRecoil        composite (9.1): a recoil shape set on the pose, faster tempo, rising
#                     tension and a fast-start transition, in one of several styles
# VaryReachExtent     post-burn-in, the second extent edit of 5.6.2: hand-to-shoulder distance
# ==================  =========================================================================

# imported (so registered) in the order the one-file module registered them, the core's first
# isort: off
from aer_robot.properties import core as _core  # noqa: F401
from aer_robot.properties.shape_keys import (
    COLLAR_STATES,
    SHAPE_ALIASES,
    SHAPE_KEY_BY_NAME,
    SHAPE_KEYS,
    SHAPE_PAIRS,
    SPINE_CLASSES,
    ShapeKey,
    ShapeValue,
    canonical_keys,
    check_shape_value,
    posture_values,
)
from aer_robot.properties.shape_sets import (
    FRAMES,
    AdjustBalance,
    SetCharShapeParam,
    SetPosture,
    SetReach,
    ShapeSetCall,
    parse_shape_set_call,
    resolve_shape_set,
    shapesets_dir,
)
from aer_robot.properties.shape_edits import (
    RECOIL_STYLES,
    CreateRecoil,
    RecoilStyle,
    VaryReachExtent,
    arm_lengths_m,
    reach_extent,
)
# isort: on

__all__ = [
    "COLLAR_STATES", "FRAMES", "RECOIL_STYLES", "SHAPE_ALIASES", "SHAPE_KEYS",
    "SHAPE_KEY_BY_NAME", "SHAPE_PAIRS", "SPINE_CLASSES", "AdjustBalance", "CreateRecoil",
    "RecoilStyle", "SetCharShapeParam", "SetPosture", "SetReach", "ShapeKey", "ShapeSetCall",
    "ShapeValue", "VaryReachExtent", "arm_lengths_m", "canonical_keys", "check_shape_value",
    "parse_shape_set_call", "posture_values", "reach_extent", "resolve_shape_set",
    "shapesets_dir",
]
