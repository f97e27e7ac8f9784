"""Shared fixtures: a CLI runner that drives nhmr-exp in-process (never via sys.argv)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"
# Hydra's logging writes to the stream it found at start-up; CliRunner swaps the streams, so tests
# keep Hydra's own log handlers off (the job's app.log is still written by the file handler).
QUIET = ["hydra/hydra_logging=disabled", "hydra/job_logging=disabled"]


@pytest.fixture
def cli(tmp_path, monkeypatch):
    """Invoke the Typer app in-process inside tmp_path; returns the click Result."""
    from typer.testing import CliRunner

    from nhmr_exp.cli import app

    monkeypatch.chdir(tmp_path)
    runner = CliRunner()

    def invoke(*args: str, quiet: bool = True):
        argv = list(args)
        if quiet and argv and argv[0] in ("run", "sweep", "paper"):
            argv = argv + QUIET
        return runner.invoke(app, argv, catch_exceptions=False)

    return invoke


@pytest.fixture(autouse=True)
def _fresh_loky_workers():
    """joblib keeps its loky worker processes alive between calls, in the working directory
    they started in; Hydra's joblib launcher resolves a relative hydra.sweep.dir there. Shut
    them down after each test so that no test inherits another test's folder (the
    nhmr_joblib launcher itself runs jobs in the launching directory)."""
    yield
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:  # pragma: no cover
        return
    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True)
        reusable_executor._executor = None
