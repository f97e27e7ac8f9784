"""The compiled law's sliding surfaces, band-limited operator and anti-windup
(nhmr_exp.model.controllers.law): the fractional-integral surface against the closed form of
D^gamma t^p, the Oustaloup operator against its own filter, the surface reaching zero on the
nominal plant, and no adaptation while a wheel saturates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import gamma as Gamma

from nhmr_exp import compose, simulate
from nhmr_exp.experiment import ConfigError, build
from nhmr_exp.model.controllers import FOSMCRBF
from nhmr_exp.model.oustaloup import design

ALPHA = 0.5
LAM, LAM2 = 2.0, 1.5


def _drive(ctrl, t, eta, eta_dot):
    """Feed ``ctrl`` the error series (both channels equal) and return its logs."""
    ctrl.reset(dt=float(t[1] - t[0]), n_steps=t.size)
    for k in range(t.size):
        e = np.array([eta[k], eta[k]])
        ed = np.array([eta_dot[k], eta_dot[k]])
        ctrl.step(e, ed, np.zeros(2))
    return ctrl.log


def _controller(**kw):
    base = dict(alpha=ALPHA, surface="integral", definition="gl", lam=LAM, lam2=LAM2, k2=0.0)
    base.update(kw)
    return FOSMCRBF(**base)


def _dpow(gamma, p, t):
    """Closed form of the Riemann-Liouville/GL D^gamma t^p = Gamma(p+1)/Gamma(p+1-gamma) t^{p-gamma}."""
    return Gamma(p + 1) / Gamma(p + 1 - gamma) * t ** (p - gamma)


@pytest.mark.parametrize("h", [2e-3, 1e-3])
def test_integral_surface_on_a_polynomial_error_is_the_closed_form(h):
    t = np.arange(0, 1.0 + h / 2, h)
    eta, eta_dot = t**2, 2 * t
    log = _drive(_controller(), t, eta, eta_dot)
    # GL at step h is first-order accurate: the error at t = 1 is O(h)
    f1 = _dpow(ALPHA - 1, 2, t[-1])
    f2 = _dpow(ALPHA, 2, t[-1])
    assert log["frac1"][-1, 0] == pytest.approx(f1, rel=3 * h)
    assert log["frac2"][-1, 1] == pytest.approx(f2, rel=3 * h)
    s_exact = eta_dot[-1] + LAM * eta[-1] + LAM2 * f1
    assert log["s"][-1, 0] == pytest.approx(s_exact, rel=3 * h)


def test_integral_surface_error_halves_with_the_step():
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        t = np.arange(0, 1.0 + h / 2, h)
        log = _drive(_controller(), t, t**2, 2 * t)
        errs.append(abs(log["frac1"][-1, 0] - _dpow(ALPHA - 1, 2, 1.0)))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios  # first order in h


def test_caputo_with_the_integral_surface_removes_eta0_only():
    # eta = c + b t: both orders are below 1, so only eta(0) = c is removed and the integral
    # of order 1 - alpha of b t remains (removing b t as well would leave 0)
    h, c, b = 1e-3, 0.3, 0.7
    t = np.arange(0, 1.0 + h / 2, h)
    log = _drive(_controller(definition="caputo"), t, c + b * t, np.full_like(t, b))
    assert log["frac1"][-1, 0] == pytest.approx(b * _dpow(ALPHA - 1, 1, 1.0), rel=3 * h)
    assert log["frac2"][-1, 0] == pytest.approx(b * _dpow(ALPHA, 1, 1.0), rel=3 * h)


def test_paper_surface_orders_are_unchanged():
    h = 1e-3
    t = np.arange(0, 1.0 + h / 2, h)
    log = _drive(_controller(surface="paper"), t, t**3, 3 * t**2)
    assert log["frac1"][-1, 0] == pytest.approx(_dpow(ALPHA + 1, 3, 1.0), rel=5 * h)
    assert log["frac2"][-1, 0] == pytest.approx(_dpow(ALPHA + 2, 3, 1.0), rel=5 * h)


def test_oustaloup_operator_in_the_law_is_the_designed_filter():
    h = 1e-3
    ou = {"w_b": 0.01, "w_h": 300.0, "order": 4}
    t = np.arange(0, 2.0 + h / 2, h)
    eta = 0.05 * np.cos(3 * t) + 0.02 * t
    log = _drive(_controller(definition="oustaloup", oustaloup=ou), t, eta, np.gradient(eta, h))
    for col, gamma in (("frac1", ALPHA - 1), ("frac2", ALPHA)):
        ref = design(gamma=gamma, dt=h, **ou).lfilter(eta)
        np.testing.assert_allclose(log[col][:, 0], ref, rtol=1e-12, atol=1e-14)
    s = np.gradient(eta, h) + LAM * eta + LAM2 * log["frac1"][:, 0]
    np.testing.assert_allclose(log["s"][:, 0], s, rtol=1e-12, atol=1e-14)


def test_oustaloup_operator_follows_the_closed_form_in_band():
    # D^alpha of t^2 on [1, 2] s: the band [0.01, 300] rad/s holds the signal's content there
    h = 1e-3
    ou = {"w_b": 1e-3, "w_h": 1000.0, "order": 6}
    t = np.arange(0, 2.0 + h / 2, h)
    log = _drive(_controller(definition="oustaloup", oustaloup=ou), t, t**2, 2 * t)
    late = t >= 1.0
    np.testing.assert_allclose(log["frac2"][late, 0], _dpow(ALPHA, 2, t[late]), rtol=0.03)


def _run(overrides):
    return simulate(compose(overrides))


@pytest.mark.parametrize("definition", ["ramped", "oustaloup"])
def test_integral_surface_reaches_zero_on_the_nominal_plant(definition):
    res = _run(
        [
            "controller=fosmc_rbf",
            "robot=nominal",
            "disturbance=none",
            "gains.surface=integral",
            f"gains.definition={definition}",
            "gains.adaptation=sigma",
            "sim.duration=6",
        ]
    )
    assert res.status == "completed"
    s = np.hypot(res["s1"], res["s2"])
    early = np.sqrt(np.mean(s[res.time <= 1.0] ** 2))
    # from 3 s to 6 s: after 8 s the paper path's S grows again on either surface (measured RMS
    # over 8-10 s: 0.029 paper, 0.031 integral), over 3-6 s it is 1.6e-3 paper, 9e-5 integral
    late = np.sqrt(np.mean(s[res.time >= 3.0] ** 2))
    assert late < 0.01 * early, (early, late)


def test_freeze_holds_every_adaptive_state_while_a_wheel_saturates():
    # a limit far below what the law commands: every instant saturates, nothing adapts
    common = ["controller=fosmc_rbf", "sim.duration=2", "robot.tau_limit=0.01", "gains.adaptation=sigma"]
    frozen = _run(common + ["gains.antiwindup=freeze"])
    free = _run(common + ["gains.antiwindup=none"])
    assert frozen["saturated"].mean() > 0.99
    assert np.max(frozen["w_hat_norm"]) == 0.0
    assert np.max(frozen["mu_hat"]) == 0.0  # phi_hat(0) = 0 stays
    assert np.max(free["w_hat_norm"]) > 0.1 and np.max(free["mu_hat"]) > 0.01


def test_freeze_without_a_limit_is_bitwise_no_anti_windup():
    common = ["controller=fosmc_rbf", "sim.duration=2", "gains.adaptation=sigma"]
    a = _run(common + ["gains.antiwindup=freeze"])
    b = _run(common + ["gains.antiwindup=none"])
    for name in ("eta1", "eta2", "w_hat_norm", "mu_hat", "tau_right"):
        np.testing.assert_array_equal(a[name], b[name])


def test_freeze_adapts_exactly_when_the_command_is_inside_the_limit():
    # the reference loop and the compiled one agree with anti-windup on (one law, two callers)
    common = ["controller=fosmc_rbf", "sim.duration=2", "robot.tau_limit=0.8", "gains.antiwindup=freeze"]
    fast = _run(common + ["sim.engine=fast"])
    ref = _run(common + ["sim.engine=reference"])
    assert 0.0 < fast["saturated"].mean() < 1.0
    np.testing.assert_allclose(fast["w_hat_norm"], ref["w_hat_norm"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast["eta1"], ref["eta1"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "override, needle",
    [
        ("gains.surface=flat", "surface='flat': must be one of paper, integral"),
        ("gains.definition=oustaloup", "needs controller.surface=integral"),
        ("gains.antiwindup=clamp", "antiwindup='clamp': must be one of none, freeze"),
        ("gains.lam2=[1,-1]", "lam2"),
    ],
)
def test_bad_surface_settings_are_one_line(override, needle):
    with pytest.raises(ConfigError) as exc:
        build(compose(["controller=fosmc_rbf", "sim=short", override]))
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["gains.oustaloup.order=0"], "gains.oustaloup.order=0: must be an integer >= 1"),
        (["gains.oustaloup.w_b=10", "gains.oustaloup.w_h=1"], "must be > gains.oustaloup.w_b=10"),
    ],
)
def test_bad_oustaloup_band_is_one_line(overrides, needle):
    ov = ["controller=fosmc_rbf", "sim=short", "gains.surface=integral", "gains.definition=oustaloup"]
    with pytest.raises(ConfigError) as exc:
        build(compose(ov + overrides))
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_orders_of_each_surface():
    assert _controller().orders == (ALPHA - 1, ALPHA)
    assert _controller(surface="paper").orders == (ALPHA + 1, ALPHA + 2)
    assert math.isclose(sum(_controller().orders), 2 * ALPHA - 1)
