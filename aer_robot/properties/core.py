"""The shipped properties of the planning core (thesis 5.1, 5.6, 6.1.3-6.1.4, 6.3, 8.1-8.3).

Importing this module registers them all: values and timing (:mod:`.timing`), transition
(:mod:`.transition`), post-burn-in and generator (:mod:`.post_burn_in`). Shape-solver
properties (5.2-5.5, 9.1-9.2) are in :mod:`aer_robot.properties.shape`; they load here so
sketches parse, and are applied by the plugged-in body shape solver (M2).
"""

from __future__ import annotations

# imported (so registered) in the order the one-file module registered them: the registry
# keeps insertion order, which did-you-mean suggestions see
# isort: off
from aer_robot.properties.timing import (
    SetDOFValue,
    SetDuration,
    SetHoldTime,
    SetRhythm,
    Synchronize,
    SyncToBeats,
    VarySuccession,
    beat_pattern,
    beat_time,
)
from aer_robot.properties.transition import (
    ApplyOffsetCurve,
    SetDamping,
    SetShake,
    SetTension,
    SetTensionValues,
    SetTransitionFunction,
)
from aer_robot.properties.post_burn_in import (
    GenerateWeightShifts,
    VaryAmplitude,
    VaryExtent,
    amplitude_about_averages,
)
# isort: on

__all__ = [
    "ApplyOffsetCurve", "GenerateWeightShifts", "SetDOFValue", "SetDamping", "SetDuration",
    "SetHoldTime", "SetRhythm", "SetShake", "SetTension", "SetTensionValues",
    "SetTransitionFunction", "SyncToBeats", "Synchronize", "VaryAmplitude", "VaryExtent",
    "VarySuccession", "amplitude_about_averages", "beat_pattern", "beat_time",
]
