"""Where rehearsal verdicts are kept for the streamer (thesis 7.5: rehearse before performing).

Verdicts are found by the plan's hash and the robot's configuration hash
(:func:`robot_config_hash`: the TOML, the model and every file it loads), so editing either
invalidates them. :func:`record_verdict` writes one record per pair atomically; only a
dynamic rehearsal on the plain floor validates (sticky ground is kept apart as
``exploration``). :func:`find_verdict` returns it or None. The directory is
``$AER_VALIDATION_DIR`` or ``~/.cache/aer-robot/validations/``. docs/rehearsal.md, "The
verdict store".
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final

from aer_robot.robot_config import RobotConfig
from aer_robot.sim.errors import SimError

ENV_DIR: Final = "AER_VALIDATION_DIR"
FORMAT: Final = "aer-verdict/1"


def validation_dir() -> Path:
    """``$AER_VALIDATION_DIR`` or ``~/.cache/aer-robot/validations``."""
    env = os.environ.get(ENV_DIR)
    return Path(env) if env else Path.home() / ".cache" / "aer-robot" / "validations"


def robot_config_hash(config: RobotConfig | Path, mjcf_path: Path,
                      model_files: Sequence[Path] = ()) -> str:
    """sha256 (hex) of the robot TOML bytes followed by the model file's bytes and then, by
    name and bytes, every other file the model loads (its includes, meshes, textures): any
    change to the robot invalidates its verdicts. ``model_files`` is that list when the
    caller has it (:attr:`aer_robot.sim.models.RobotModel.model_files`); else it is read from the
    model (:func:`aer_robot.sim.robot_import.source.model_files`)."""
    from aer_robot.sim.robot_import.source import model_files as files_of

    h = hashlib.sha256()
    # a RobotConfig's text is the file's bytes decoded (UTF-8 round-trips): no second read
    h.update(config.text.encode("utf-8") if isinstance(config, RobotConfig)
             else Path(config).read_bytes())
    h.update(Path(mjcf_path).read_bytes())
    top = Path(mjcf_path).resolve()
    files = [Path(f).resolve() for f in model_files] or files_of(top)
    for f in sorted(set(files) - {top}):
        h.update(f.name.encode())
        h.update(f.read_bytes() if f.is_file() else b"<missing>")
    return h.hexdigest()


def _check_hash(name: str, value: str) -> None:
    if len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
        raise SimError(f"{name} = {value!r}: expected a 64-digit lowercase hex sha256")


def verdict_path(plan_hash: str, robot_hash: str, directory: Path | None = None) -> Path:
    """The record file of one (plan, robot configuration) pair."""
    _check_hash("plan_hash", plan_hash)
    _check_hash("robot_hash", robot_hash)
    key = hashlib.sha256(f"{plan_hash}:{robot_hash}".encode()).hexdigest()
    return (validation_dir() if directory is None else directory) / f"{key}.json"


def record_verdict(plan_hash: str, robot_hash: str, report: Mapping[str, Any], *,
                   directory: Path | None = None) -> Path:
    """Store a validation report (``ValidationReport.to_json()``) for (plan, robot).

    The report's ``mode`` says which slot it fills; an earlier report of the same mode is
    replaced, other modes are kept. Returns the record's path.
    """
    mode = str(report.get("mode", ""))
    if not mode:
        raise SimError("record_verdict: the report has no 'mode'")
    path = verdict_path(plan_hash, robot_hash, directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = _read(path) or {"format": FORMAT, "plan_hash": plan_hash,
                             "robot_hash": robot_hash, "reports": {}}
    ground = report_ground(report)
    if mode == "dynamic" and ground != "floor":
        # sticky ground holds the feet: exploration only, never the streamer's verdict
        record.setdefault("exploration", {})[f"{mode}:{ground}"] = dict(report)
    else:
        record["reports"][mode] = dict(report)
    dyn = record["reports"].get("dynamic")
    record["ground"] = report_ground(dyn) if dyn else None
    record["validated"] = bool(dyn and dyn.get("validated") and record["ground"] == "floor")
    record["recorded_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    text = json.dumps(record, sort_keys=True, indent=1, allow_nan=False)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".verdict-", suffix=".json")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def report_ground(report: Mapping[str, Any]) -> str | None:
    """The ground a report was made on (``ground``, else ``metrics.ground``), or None."""
    g = report.get("ground")
    if g is None and isinstance(report.get("metrics"), Mapping):
        g = report["metrics"].get("ground")
    return None if g is None else str(g)


def _read(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise SimError(f"{path}: unreadable verdict record ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SimError(f"{path}: not an {FORMAT} record")
    return data


def find_verdict(plan_hash: str, robot_hash: str, *, directory: Path | None = None
                 ) -> dict[str, Any] | None:
    """The stored record for (plan, robot configuration), or None if there is none.

    Keys: ``plan_hash``, ``robot_hash``, ``validated`` (the plain-floor dynamic verdict),
    ``ground`` (of the dynamic report; ``"floor"`` for a verdict the streamer accepts),
    ``recorded_at``, ``reports`` (mode -> report JSON), ``exploration`` (sticky-ground
    reports, ``"dynamic:sticky"`` -> report JSON; never a verdict).
    """
    path = verdict_path(plan_hash, robot_hash, directory)
    data = _read(path)
    if data is None:
        return None
    if data.get("plan_hash") != plan_hash or data.get("robot_hash") != robot_hash:
        raise SimError(f"{path}: record is for another plan or robot")
    return data


__all__ = ["ENV_DIR", "find_verdict", "record_verdict", "report_ground", "robot_config_hash",
           "validation_dir", "verdict_path"]
