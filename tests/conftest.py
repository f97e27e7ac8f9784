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
