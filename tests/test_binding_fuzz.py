"""Fuzzing the whole input path: any sketch, edit or action text either loads or raises
one InputError; planning what loads never raises anything but a project error."""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aer_robot.errors import AerError, InputError
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene, shipped_registry

NAMES = [*shipped_registry().names(), "SetDuraton", "Foo", "Time", "2DHermite", "DesiredAngle"]
PATTERNS = ["{*}", "{* * * 16}", "{* * * 20-22, 29-31}", "{wave 0 1}", "{wave}", "{* 0}",
            "{* * * r_elbow_pitch}", "{* * * @arms}", "{* * * l_*}", "{}", "{* x}", "{* * * 99}",
            "{* * * 5-2}", "{a b c d e f}", "{*", "wave 0 1", ""]
WORDS = ["ABS", "REL", "AVG", "ADD", "normal", "reverse", "load", "oldMan.shp", "overshoot",
         "start", "end", "time", "wave", "nm", "local", "true", "-", "1e9", "nan", "#"]
number = st.one_of(st.floats(-1e3, 1e3, allow_nan=False).map(lambda f: f"{f:.3g}"),
                   st.integers(-5, 50).map(str), st.sampled_from([".5", "-.3", "1.", "2deg"]))
token = st.one_of(number, st.sampled_from(WORDS))
line = st.builds(lambda n, p, args: " ".join(x for x in [n, p, *args] if x),
                 st.sampled_from(NAMES), st.sampled_from(PATTERNS),
                 st.lists(token, max_size=6))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(line, min_size=1, max_size=5))
def test_edit_files_load_or_raise_one_input_error(tmp_path: Path, lines: list[str]) -> None:
    edits = tmp_path / "fuzz.edits"
    edits.write_text("\n".join(lines) + "\n")
    try:
        inputs = load_scene("greeting", edits=[str(edits)])
    except InputError as exc:
        assert exc.location.path  # every error names its place
        return
    try:
        brep = Planner().plan(inputs)
    except AerError:
        return
    brep.validate()
    lo = brep.skeleton.lower_rad
    hi = brep.skeleton.upper_rad
    for i, name in enumerate(brep.skeleton.dof_names):
        for e in brep.tracks[name]:
            assert e.value is None or lo[i] - 1e-12 <= e.value <= hi[i] + 1e-12
