"""Shared fixtures: a CLI runner that drives nhmr-exp in-process (never via sys.argv), and the one
config composer of the tests (the public ``nhmr_exp.compose``; with Hydra's own node on request)."""

from __future__ import annotations

import re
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


def compose_config(overrides=(), *, hydra: bool = False):
    """The run config from ``conf/`` and ``overrides``: :func:`nhmr_exp.compose` (the public API),
    or, with ``hydra=True``, the config with Hydra's own node (launcher, sweeper, output folders)
    through Hydra's Compose API, whose exceptions are Hydra's own."""
    if not hydra:
        import nhmr_exp

        return nhmr_exp.compose(list(overrides))
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from nhmr_exp import schema
    from nhmr_exp.paths import CONF_DIR

    schema.register()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
    finally:
        GlobalHydra.instance().clear()


@pytest.fixture
def compose():
    """:func:`compose_config`: ``compose(overrides, hydra=False)``."""
    return compose_config


@pytest.fixture
def saved_figures(monkeypatch):
    """What every figure saved by ``plots._save`` (the paper figures, ``cartesian_xy``,
    ``fair_heldout``) looked like when it was saved:
    a list of dicts with ``stem``, ``size`` (inches), ``titles`` (of every axes, left and centre)
    and ``colors`` (legend label -> the colour of its line or marker)."""
    from matplotlib.colors import to_hex

    from nhmr_exp.report import plots

    seen: list[dict] = []
    save = plots._save

    def spy(fig, out_dir, stem, formats):
        colors = {}
        for ax in fig.axes:
            for handle, label in zip(*ax.get_legend_handles_labels()):
                line = handle.lines[0] if hasattr(handle, "lines") else handle  # an errorbar container
                colors.setdefault(label, to_hex(line.get_color()))
        titles = [t for ax in fig.axes for t in (ax.get_title(loc="left"), ax.get_title()) if t]
        seen.append({"stem": stem, "size": tuple(fig.get_size_inches()), "titles": titles, "colors": colors})
        return save(fig, out_dir, stem, formats)

    monkeypatch.setattr(plots, "_save", spy)
    return seen


def assert_paper_style(figure: dict, files, controllers) -> None:
    """``figure`` (from :func:`saved_figures`) has the paper figures' style: one column wide (PDF fonts
    Type 42, PNG at its dpi), every controller in its colour of ``controller_styles`` under its
    label, and titles in words (no option names such as ``trajectory=eight_xy``)."""
    from matplotlib.colors import to_hex

    from nhmr_exp.report import plots
    from nhmr_exp.report.common import controller_label

    assert figure["size"][0] == pytest.approx(plots.PANEL_SIZE[0])
    styles = plots.controller_styles(list(controllers))
    for c in controllers:
        assert figure["colors"][controller_label(c)] == to_hex(styles[c]["color"])
    # no key=value and no snake_case option name (a formula such as "J = L²η1 + ..." is words)
    assert figure["titles"] and not any(re.search(r"\w=\w|[a-z]_[a-z]", t) for t in figure["titles"])
    for path in files:
        data = Path(path).read_bytes()
        if path.suffix == ".pdf":
            assert b"/Type3" not in data and b"/CIDFontType2" in data  # TrueType (Type 42) fonts
        if path.suffix == ".png":
            width = int.from_bytes(data[16:20], "big")
            assert width == round(plots.PANEL_SIZE[0] * plots.PNG_DPI)
