"""A non-editable install (a wheel) finds its configs (conf/ ships inside the package) and adds\nno Hydra plugin."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_carries_conf_and_runs(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("nhmr_exp-*.whl")
    target = tmp_path / "site"
    inst = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert inst.returncode == 0, inst.stderr
    assert (target / "nhmr_exp" / "conf" / "config.yaml").is_file()
    env = dict(os.environ, PYTHONPATH=str(target))
    work = tmp_path / "work"
    work.mkdir()
    probe = subprocess.run(
        [sys.executable, "-c", "import nhmr_exp.paths as p; print(p.CONF_DIR)"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()).is_relative_to(target)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "nhmr_exp.cli",
            "run",
            "sim=short",
            "log=off",
            "hydra.run.dir=out",
            "hydra/hydra_logging=disabled",
            "hydra/job_logging=disabled",
        ],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert json.loads((work / "out" / "metrics.json").read_text())["status"] == "completed"
    # the wheel registers nothing with Hydra: no hydra_plugins package of ours, and a parallel
    # sweep runs on Hydra's own sweeper and joblib launcher
    assert not (target / "hydra_plugins").exists()
    sweep = subprocess.run(
        [
            sys.executable,
            "-m",
            "nhmr_exp.cli",
            "sweep",
            "--no-report",
            "-j",
            "2",
            "sim=short",
            "log=off",
            "seed=0,1",
            "hydra.sweep.dir=sw",
            "hydra/hydra_logging=disabled",
            "hydra/job_logging=disabled",
        ],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert sweep.returncode == 0, sweep.stderr
    assert len(list((work / "sw").glob("*/metrics.json"))) == 2
    saved = (work / "sw" / "multirun.yaml").read_text()
    assert "hydra._internal.core_plugins.basic_sweeper.BasicSweeper" in saved
    assert "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher" in saved
