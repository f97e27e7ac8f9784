"""Tests of nhmr_exp.report.plots on synthetic signals."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fake_runs import signals

from nhmr_exp.report import plots
from nhmr_exp.report.plots import FIGURES, controller_colors, make_figures

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
STEMS = list(FIGURES)
#: the stems by their number in report.md
STEM = dict(enumerate(FIGURES, start=1))


@pytest.fixture(scope="module")
def runs():
    return {
        "fosmc_rbf": signals(0.1),
        "smc_rbf": signals(1.0),
        "fosmc_rbf_nochi": signals(0.5),
        "my_variant": signals(0.3),
    }


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    width, height = struct.unpack(">II", data[16:24])  # IHDR
    return width, height


@pytest.fixture(scope="module")
def drawn(runs, tmp_path_factory):
    """One make_figures call in the default formats (PNG and PDF), shared by the tests of its files."""
    import matplotlib.pyplot as plt

    out = tmp_path_factory.mktemp("figs")
    open_before = plt.get_fignums()
    paths = make_figures(runs, out, formats=("png", "pdf"))
    return out, paths, open_before, plt.get_fignums()


def test_make_figures_writes_8_figures_in_every_format(drawn):
    out, paths, open_before, open_after = drawn
    assert [p.name for p in paths] == [f"{s}.{ext}" for s in STEMS for ext in ("png", "pdf")]
    assert [s.split("_")[0] for s in STEMS] == [f"fig{k}" for k in range(1, 9)]  # numbered as in report.md
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000
        head = p.read_bytes()[:8]
        assert head == PNG_SIGNATURE if p.suffix == ".png" else head.startswith(b"%PDF-")
    assert sorted(x.name for x in out.iterdir()) == sorted(p.name for p in paths)  # no temp files
    assert open_after == open_before  # nothing left open in pyplot's registry


def test_png_is_paper_sized_at_200_dpi(drawn):
    out = drawn[0]
    w, h = _png_size(out / f"{STEM[1]}.png")
    assert w == round(3.5 * 200)  # one column wide
    assert h >= 2 * 2.6 * 200  # two stacked panels
    w3, h3 = _png_size(out / f"{STEM[3]}.png")
    assert w3 == 700 and 2 * 2.6 * 200 <= h3  # tracking panel + error panel


def test_formats_are_validated_and_runs_required(runs, tmp_path):
    with pytest.raises(ValueError, match="bmpx"):
        make_figures(runs, tmp_path, formats=("bmpx",))
    with pytest.raises(ValueError):
        make_figures({}, tmp_path)
    assert not list(tmp_path.iterdir())  # refused before anything is drawn
    assert plots.check_formats([".SVG", "png", "PNG"]) == ["svg", "png"]  # normalised, duplicates dropped
    # any format matplotlib writes goes through the same path: one figure set in SVG
    one = {"fosmc_rbf": runs["fosmc_rbf"]}
    paths = make_figures(one, tmp_path / "svg", formats=(".SVG",))
    assert [p.suffix for p in paths] == [".svg"] * 8
    assert paths[0].read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_diverged_and_incomplete_runs_do_not_break_figures(tmp_path):
    runs = {
        "fosmc_rbf": signals(0.1),
        "fosmc_rbf_nochi": signals(0.5, t_end=6.0, n=241, diverge=True),
        "smc_rbf": signals(1.0).drop(columns=["tau_left", "x"]),  # signals not recorded
    }
    paths = make_figures(runs, tmp_path, formats=("png",), diverged=["fosmc_rbf_nochi"])
    assert len(paths) == 8 and all(p.stat().st_size > 1000 for p in paths)


def test_clip_keeps_range_of_well_behaved_curves():
    limits = []
    normal = [np.array([-0.4, 1.0, 0.0])]
    assert plots._clip(lambda lo, hi: limits.append((lo, hi)), normal, [np.array([0.0, 1e6])])
    lo, hi = limits[0]
    assert -0.6 < lo < -0.4 and 1.0 < hi < 1.2
    assert not plots._clip(lambda lo, hi: limits.append((lo, hi)), normal, [np.array([0.0, 1.5])])
    assert len(limits) == 1


def test_colors_are_fixed_per_controller_and_distinct():
    a = controller_colors(["fosmc_rbf", "smc_rbf"])
    b = controller_colors(["zeta", "fosmc_rbf_nochi", "fosmc_rbf", "alpha", "smc_rbf"])
    assert a["fosmc_rbf"] == b["fosmc_rbf"] and a["smc_rbf"] == b["smc_rbf"]
    assert len(set(b.values())) == len(b)


def test_a_colour_or_marker_claimed_by_a_display_node_is_not_handed_out_again():
    # every built-in controller at once: those without their own colour or marker (smc, ctc_pd)
    # get free ones, never one of fosmc_rbf_hw's
    names = ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf", "fosmc_rbf_hw", "smc", "ctc_pd", "fierro_lewis"]
    colors = controller_colors(names)
    styles = plots.controller_styles(names)
    assert len(set(colors.values())) == len(names), colors
    assert len({s["marker"] for s in styles.values()}) == len(names), styles


@pytest.mark.parametrize(
    ("reduction", "v1", "nu2"),
    [("y_theta", "$y$ [m]", r"$\dot{\theta}$ [rad/s]"), ("v_omega", "$s$ [m]", r"$\omega$ [rad/s]")],
)
def test_axis_labels_follow_the_reduction(reduction, v1, nu2):
    specs = plots._specs(reduction)
    assert specs[STEM[3]][0].ylabel == v1
    assert specs[STEM[6]][0].ylabel == nu2
    assert specs[STEM[1]][0].ylabel.endswith("[m]")
    assert specs[STEM[1]][1].ylabel.endswith("[rad]")
    assert specs[STEM[3]][0].reference == "vd1"


# --------------------------------------------------------------------------
# publication-ready output
# --------------------------------------------------------------------------


def test_pdf_embeds_truetype_fonts_not_type3(drawn):
    paths = [p for p in drawn[1] if p.suffix == ".pdf"]
    assert len(paths) == 8
    for path in paths:
        data = path.read_bytes()
        subtypes = set(re.findall(rb"/Subtype\s*/(Type3|TrueType|Type0|CIDFontType2|Type1)", data))
        assert b"Type3" not in subtypes, path.name
        assert subtypes & {b"TrueType", b"CIDFontType2"}, (path.name, subtypes)
    # the setting stays local: the global rcParams are untouched
    import matplotlib

    assert matplotlib.rcParams["pdf.fonttype"] == matplotlib.rcParamsDefault["pdf.fonttype"]


def test_every_controller_has_its_own_line_style_and_marker():
    names = ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf", "fosmc_rbf_hw", "ctc_pd", "smc", "mine", "other"]
    styles = plots.controller_styles(names)
    pairs = {(str(s["linestyle"]), s["marker"]) for s in styles.values()}
    assert len(pairs) == len(names)
    assert len({s["marker"] for s in styles.values()}) == len(names)  # markers alone tell them apart


def test_torque_figure_has_one_panel_per_controller(runs):
    from matplotlib.figure import Figure

    ctx = plots._Ctx(runs, ())
    fig = Figure()
    plots._torque_panels(fig, ctx)
    assert len(fig.axes) == len(runs)
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert titles == [ctx.labels[n] for n in ctx.order]


def test_tracking_and_eta_figures_show_the_differences(runs):
    specs = plots._specs("y_theta")
    assert [p.minus for p in specs[STEM[3]]] == [None, "vd1"]  # an error panel under v1
    assert [p.minus for p in specs[STEM[4]]] == [None, "vd2"]
    assert all(p.inset for p in specs[STEM[1]])


def test_reference_path_follows_the_constraint_closed_form():
    # y_theta: theta_d = pi/4 constant, y_d = 0.3 t => x_d = x0 + 0.3 t cot(pi/4) = x0 + 0.3 t (eq. 2)
    t = np.linspace(0.0, 10.0, 101)
    frame = pd.DataFrame(
        {
            "time": t,
            "vd1": 0.3 * t,
            "vd2": np.full_like(t, np.pi / 4),
            "vd_dot1": np.full_like(t, 0.3),
            "x": np.full_like(t, 2.0),
            "y": 0.3 * t,
        }
    )
    xd, yd = plots.reference_path(frame, "y_theta")
    np.testing.assert_allclose(xd, 2.0 + 0.3 * t, atol=1e-12)
    np.testing.assert_allclose(yd, 0.3 * t)
    # v_omega: s_dot = 1, theta_d = 0 => x_d = x0 + eta1(0) + t, y_d = y0
    frame = pd.DataFrame(
        {
            "time": t,
            "vd1": t,
            "vd2": np.zeros_like(t),
            "vd_dot1": np.ones_like(t),
            "x": np.zeros_like(t),
            "y": np.ones_like(t),
            "eta1": np.full_like(t, 0.05),
        }
    )
    xd, yd = plots.reference_path(frame, "v_omega")
    np.testing.assert_allclose(xd, 0.05 + t, atol=1e-12)
    np.testing.assert_allclose(yd, 1.0)
    assert plots.reference_path(frame.drop(columns="vd2"), "y_theta") is None


# --------------------------------------------------------------------------
# decimation for drawing: min/max envelope per time bucket
# --------------------------------------------------------------------------


def test_envelope_keeps_the_exact_min_and_max_of_every_bucket_closed_form():
    # a chattering signal: y_k = t_k + 0.5 (-1)^k, t_k = k dt.  In a bucket holding samples a..b the
    # maximum is 0.5 + t of the last even k, the minimum -0.5 + t of the first odd k (closed form)
    n, buckets, dt = 100_000, 100, 1e-3
    k = np.arange(n)
    t = k * dt
    y = t + 0.5 * (-1.0) ** k
    idx = plots.envelope_indices(t, y, buckets=buckets)
    assert idx.size <= 2 * buckets + 2 and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == n - 1  # the curve starts and ends where the data does
    span = t[-1] - t[0]
    bucket_of = np.minimum((t / span * buckets).astype(int), buckets - 1)
    for j in range(buckets):
        members = k[bucket_of == j]
        a, b = members[0], members[-1]
        last_even = b if b % 2 == 0 else b - 1
        first_odd = a if a % 2 == 1 else a + 1
        kept = idx[bucket_of[idx] == j]
        assert y[kept].max() == pytest.approx(last_even * dt + 0.5, abs=1e-12)
        assert y[kept].min() == pytest.approx(first_odd * dt - 0.5, abs=1e-12)
    # a smooth signal: sin(2 pi t) over one period in 4 buckets reaches exactly +-1 in buckets 1 and 3
    t = np.linspace(0.0, 1.0, 40_001)
    idx = plots.envelope_indices(t, np.sin(2 * np.pi * t), buckets=4)
    assert np.sin(2 * np.pi * t[idx]).max() == pytest.approx(1.0, abs=1e-12)
    assert np.sin(2 * np.pi * t[idx]).min() == pytest.approx(-1.0, abs=1e-12)


def test_envelope_keeps_gaps_and_parametric_extremes_and_small_series():
    t = np.linspace(0.0, 10.0, 10_001)
    y = np.sin(t)
    y[4000:4010] = np.nan  # a gap must stay a gap (the line breaks), not be bridged
    idx = plots.envelope_indices(t, y, buckets=50)
    assert idx.size < 300
    assert np.isnan(y[idx]).sum() == 1 and 4000 in idx  # one NaN breaks the line
    assert {3999, 4010} <= set(idx)  # the stretches end and start where the data does
    # x-y path: the extremes of both coordinates are kept
    x, yy = np.cos(3 * t), np.sin(5 * t)
    idx = plots.envelope_indices(t, x, yy, buckets=20)
    assert x[idx].max() == x.max() and x[idx].min() == x.min()
    assert yy[idx].max() == yy.max() and yy[idx].min() == yy.min()
    # short series, unsorted time: every sample
    assert np.array_equal(plots.envelope_indices(t[:100], y[:100], buckets=50), np.arange(100))
    assert plots.envelope_indices(t[::-1], y, buckets=50).size == t.size
    with pytest.raises(ValueError, match="buckets"):
        plots.envelope_indices(t, y, buckets=0)


def test_drawn_curves_are_decimated_to_the_envelope(runs):
    from matplotlib.figure import Figure

    long = {name: signals(s, n=40_001) for name, s in (("fosmc_rbf", 0.1), ("smc_rbf", 1.0))}
    long["smc_rbf"]["tau_right"] += 3.0 * (-1.0) ** np.arange(40_001)  # chattering torque
    ctx = plots._Ctx(long, ())
    fig = Figure()
    plots._torque_panels(fig, ctx)
    for ax in fig.axes:
        for line in ax.get_lines():
            assert len(line.get_xdata()) <= 2 * plots.ENVELOPE_BUCKETS + 2
    chatter = fig.axes[ctx.order.index("smc_rbf")].get_lines()[0].get_ydata()
    assert chatter.max() == long["smc_rbf"]["tau_right"].max()  # the true extremes are drawn
    assert chatter.min() == long["smc_rbf"]["tau_right"].min()
