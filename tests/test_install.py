"""A non-editable install, run from another directory, finds its configs and models.

Builds a wheel-style install of this checkout into a fresh virtual environment (no network:
the dependencies are reused from the running environment through a .pth file) and runs
``aer plan`` on a shipped scene from a temporary working directory.
"""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import sysconfig
import tomllib
import venv
from pathlib import Path

from setuptools import find_packages


def test_non_editable_install_from_elsewhere(repo: Path, tmp_path: Path) -> None:
    env_dir = tmp_path / "env"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    target = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                             "['purelib'])"], capture_output=True, text=True, check=True
                            ).stdout.strip()
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", target, str(repo)],
        check=True, cwd=tmp_path, timeout=300,
    )
    # dependencies (numpy, mujoco, ...) from this interpreter's site-packages, after ours
    deps = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (Path(target) / "zz_deps.pth").write_text("\n".join(deps) + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    out = subprocess.run(
        [str(py), "-c", "import sys; from aer_robot.cli import main; "
         "sys.exit(main(['plan', 'greeting', '--sketch', 'old_man', '-o', 'p.json', '--json']))"],
        cwd=work, capture_output=True, text=True, env=env, timeout=120,
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["robot"] == "aer_humanoid" and summary["elements"] > 40
    # the install really is the copy in the venv, not this checkout
    where = subprocess.run([str(py), "-c", "import aer_robot, aer_robot.sim; "
                            "print(aer_robot.__file__); import importlib.resources as r; "
                            "print((r.files('aer_robot.sim') / 'models' / 'aer_humanoid.xml')"
                            ".is_file())"],
                           cwd=work, capture_output=True, text=True, env=env, check=True)
    path, has_model = where.stdout.split()
    assert str(repo) not in path and has_model == "True"
    # no generic top-level names installed (issue 14, 8): sim/ and hardware/ are
    # aer_robot.sim and aer_robot.hardware
    for generic in ("sim", "hardware"):
        gone = subprocess.run([str(py), "-c", f"import {generic}"], cwd=work,
                              capture_output=True, text=True, env=env)
        assert gone.returncode == 1 and "ModuleNotFoundError" in gone.stderr, gone.stderr
    assert not (Path(target) / "sim").exists() and not (Path(target) / "hardware").exists()
    assert (Path(target) / "aer_robot" / "hardware" / "emulator" / "__main__.py").is_file()


def test_pyproject_lists_every_package(repo: Path) -> None:
    """pyproject's package list (written out: the configs come from another folder) is every
    package of the tree, sim and hardware through their links: a package split out of a
    module and left off the list would be missing from a non-editable install."""
    listed = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"]
    found = set(find_packages(where=str(repo), include=["aer_robot", "aer_robot.*"]))
    assert set(listed) == found | {"aer_robot.configs"}, (
        sorted(found - set(listed)), sorted(set(listed) - found))
    assert {"aer_robot.sim.shape", "aer_robot.hardware.emulator"} <= found
