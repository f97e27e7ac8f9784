"""Tests of nhmr_exp.model.fractional against closed forms of the GL/RL/Caputo derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import binom
from scipy.special import gamma as Gamma

from nhmr_exp.model.fractional import (
    DEFINITIONS,
    GLDerivative,
    gl_derivative,
    gl_weights,
    short_memory_bound,
    smooth_ramp,
)


def _grid(t_end, dt):
    n = int(round(t_end / dt)) + 1
    return np.arange(n) * dt


def _power_rel_error(order, p, dt, t_end=1.0):
    t = _grid(t_end, dt)
    d = gl_derivative(t**p, order, dt)
    exact = Gamma(p + 1) / Gamma(p + 1 - order) * t_end ** (p - order)
    return abs(d[-1] - exact) / abs(exact)


# ---------------------------------------------------------------------------
# Weights
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("order", [0.3, 0.5, 1.0, 1.5, 2.5, 3.7])
def test_gl_weights_equal_signed_binomials(order):
    n = 400
    w = gl_weights(order, n)
    j = np.arange(n)
    ref = (-1.0) ** j * binom(order, j)
    np.testing.assert_allclose(w, ref, rtol=1e-10, atol=1e-300)
    assert w[0] == 1.0


def test_gl_weights_special_cases():
    np.testing.assert_array_equal(gl_weights(0.0, 5), [1.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(gl_weights(1.0, 4), [1.0, -1.0, 0.0, 0.0])
    np.testing.assert_allclose(gl_weights(2.0, 4), [1.0, -2.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="n="):
        gl_weights(0.5, 0)
    # sum of the first k+1 weights of order g is the k-th weight of order g - 1
    g = 1.5
    np.testing.assert_allclose(np.cumsum(gl_weights(g, 50)), gl_weights(g - 1.0, 50), rtol=1e-12)


# ---------------------------------------------------------------------------
# Closed forms D^g t^p = Gamma(p+1)/Gamma(p+1-g) t^(p-g) and convergence
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
@pytest.mark.parametrize("p", [1, 2, 3])
def test_gl_power_closed_form_and_first_order_convergence(order, p):
    e1 = _power_rel_error(order, p, 1e-3)
    e2 = _power_rel_error(order, p, 5e-4)
    assert e1 < 1e-2
    ratio = e1 / e2
    assert 1.8 <= ratio <= 2.2, ratio


def test_gl_sqrt_half_order_converges_faster():
    """D^{1/2} t^{1/2} = Gamma(3/2) is constant: the O(dt) error term vanishes
    (its coefficient has 1/Gamma(p - g) = 1/Gamma(0) = 0) and the observed
    order is 3/2 (ratio 2^1.5 = 2.83)."""
    e1 = _power_rel_error(0.5, 0.5, 1e-3)
    e2 = _power_rel_error(0.5, 0.5, 5e-4)
    assert e1 < 1e-4
    assert e1 / e2 == pytest.approx(2.0**1.5, rel=0.05)


@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_gl_of_constant_is_rl_start_term_and_caputo_is_zero(order):
    c = -1.7
    errs = []
    for dt in (1e-3, 5e-4):
        t = _grid(1.0, dt)
        f = np.full(t.size, c)
        d = gl_derivative(f, order, dt)
        exact = c * t[1:] ** (-order) / Gamma(1 - order)
        # at t = 1 and along the grid away from the first samples
        errs.append(abs(d[-1] - exact[-1]) / abs(exact[-1]))
        k = t.size // 10
        np.testing.assert_allclose(d[k:], exact[k - 1 :], rtol=2e-2)
        # Caputo of a constant is zero: estimated and explicit initial values
        dc = gl_derivative(f, order, dt, definition="caputo")
        assert np.max(np.abs(dc)) < 1e-12 * dt ** (-order)
        dc2 = gl_derivative(f, order, dt, definition="caputo", initial=[c, 0.0, 0.0])
        assert np.max(np.abs(dc2)) == 0.0
    assert errs[0] < 1e-2
    assert 1.8 <= errs[0] / errs[1] <= 2.2


@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_caputo_of_polynomial_removes_taylor_terms(order):
    """Caputo D^g (a + b t + c t^2 + t^3) = sum over terms of degree >= ceil(g)."""
    dt = 5e-4
    t = _grid(1.0, dt)
    a, b, c = 0.7, -1.3, 0.4
    f = a + b * t + c * t**2 + t**3
    d = gl_derivative(f, order, dt, definition="caputo", initial=[a, b, 2 * c])
    n0 = math.ceil(order)
    coef = {0: a, 1: b, 2: c, 3: 1.0}
    exact = sum(coef[p] * Gamma(p + 1) / Gamma(p + 1 - order) for p in range(n0, 4))
    assert d[-1] == pytest.approx(exact, rel=5e-3)


# ---------------------------------------------------------------------------
# Online operator and FFT path
# ---------------------------------------------------------------------------


def _test_signal(t):
    return np.stack([0.3 + 0.8 * t + np.sin(3.0 * t) - 0.5 * t**2, -0.2 + np.cos(2.0 * t) * np.exp(-t)], axis=-1)


def _d_signal0(t_not_used=None):
    # f(0), f'(0), f''(0) of _test_signal
    return [np.array([0.3 + 0.0, -0.2 + 1.0]), np.array([0.8 + 3.0, -1.0]), np.array([-1.0, 1.0 - 4.0 + 0.0])]


@pytest.mark.parametrize("definition", DEFINITIONS)
@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_online_equals_offline(definition, order):
    dt = 1e-3
    t = _grid(1.5, dt)
    f = _test_signal(t)
    initial = _d_signal0() if definition == "caputo" else None
    off = gl_derivative(f, order, dt, definition=definition, initial=initial, ramp_s=0.4)
    op = GLDerivative(order=order, dt=dt, n_max=t.size, width=2, definition=definition, initial=initial, ramp_s=0.4)
    on = np.array([op.push(row) for row in f])
    roundoff = 1e-12 * dt ** (-order) * np.abs(f).max()
    np.testing.assert_allclose(on, off, rtol=1e-9, atol=roundoff)
    with pytest.raises(IndexError):
        op.push(f[0])


def test_online_caputo_requires_initial_and_checks_args():
    with pytest.raises(ValueError, match="initial"):
        GLDerivative(order=1.5, dt=1e-3, n_max=10, definition="caputo")
    with pytest.raises(ValueError, match="definition"):
        GLDerivative(order=1.5, dt=1e-3, n_max=10, definition="riemann")
    with pytest.raises(ValueError, match="order"):
        GLDerivative(order=0.0, dt=1e-3, n_max=10, definition="gl")
    with pytest.raises(ValueError, match="memory_s"):
        GLDerivative(order=0.5, dt=1e-3, n_max=10, definition="gl", memory_s=1e-4)
    with pytest.raises(ValueError, match="definition"):
        gl_derivative(np.ones(5), 0.5, 1e-3, definition="riemann")
    with pytest.raises(ValueError, match="method"):
        gl_derivative(np.ones(5), 0.5, 1e-3, method="fast")


@pytest.mark.parametrize("definition", DEFINITIONS)
@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_fft_equals_direct_everywhere(definition, order):
    dt = 1e-3
    t = _grid(2.0, dt)
    f = _test_signal(t)
    kw = dict(definition=definition, initial=_d_signal0() if definition == "caputo" else None)
    direct = gl_derivative(f, order, dt, method="direct", **kw)
    fft = gl_derivative(f, order, dt, method="fft", **kw)
    assert fft.shape == direct.shape == f.shape
    roundoff = 1e-11 * dt ** (-order) * np.abs(f).max()
    np.testing.assert_allclose(fft, direct, rtol=1e-8, atol=roundoff)
    # the first samples too (a circular FFT would wrap the tail onto them)
    np.testing.assert_allclose(fft[:20], direct[:20], rtol=1e-8, atol=roundoff)
    # 1-D input works the same
    np.testing.assert_allclose(
        gl_derivative(
            f[:, 0],
            order,
            dt,
            method="fft",
            **{**kw, "initial": None if kw["initial"] is None else [v[0] for v in kw["initial"]]},
        ),
        direct[:, 0],
        rtol=1e-8,
        atol=roundoff,
    )


@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_short_memory_error_within_bound(order):
    dt = 1e-3
    memory_s = 0.2
    t = _grid(2.0, dt)
    f = np.stack([0.5 + np.cos(t), 1.0 - 0.5 * np.sin(4 * t)], axis=-1)
    f_max = 1.5  # both |f| <= 1.5
    full = GLDerivative(order=order, dt=dt, n_max=t.size, width=2, definition="gl")
    short = GLDerivative(order=order, dt=dt, n_max=t.size, width=2, definition="gl", memory_s=memory_s)
    d_full = np.array([full.push(r) for r in f])
    d_short = np.array([short.push(r) for r in f])
    L = int(round(memory_s / dt))
    # identical while the whole history fits in the window
    np.testing.assert_allclose(d_short[: L + 1], d_full[: L + 1], rtol=1e-12, atol=1e-9)
    for tk in (0.25, 0.5, 1.0, 1.5, 2.0):
        k = int(round(tk / dt))
        err = np.max(np.abs(d_short[k] - d_full[k]))
        bound = short_memory_bound(order, dt, memory_s, f_max, tk)
        assert err > 0.0
        assert err <= bound * (1 + 1e-9), (tk, err, bound)
    # for large L the bound tends to f_max (memory^-g - t^-g) / |Gamma(1 - g)|
    # (Podlubny's f_max memory^-g / |Gamma(1 - g)| as t -> infinity)
    b = short_memory_bound(order, 1e-4, memory_s, f_max, 50.0)
    approx = f_max * (memory_s ** (-order) - 50.0 ** (-order)) / abs(Gamma(1 - order))
    assert b == pytest.approx(approx, rel=1e-2)
    assert short_memory_bound(order, dt, memory_s, f_max, 0.1) == 0.0


# ---------------------------------------------------------------------------
# Start-up treatments
# ---------------------------------------------------------------------------


def test_smooth_ramp_properties():
    ramp_s = 0.5
    assert smooth_ramp(0.0, ramp_s) == 0.0
    assert smooth_ramp(ramp_s, ramp_s) == 1.0
    assert smooth_ramp(3.0, ramp_s) == 1.0 and smooth_ramp(-1.0, ramp_s) == 0.0
    assert smooth_ramp(0.25, ramp_s) == pytest.approx(0.5)
    t = np.linspace(0, ramp_s, 2001)
    r = smooth_ramp(t, ramp_s)
    assert np.all(np.diff(r) >= 0)
    # rho, rho', rho'' vanish at 0 (and rho', rho'' at ramp_s): rho ~ 10 (t/ramp)^3
    h = 1e-4
    assert smooth_ramp(h, ramp_s) == pytest.approx(10 * (h / ramp_s) ** 3, rel=1e-3)
    assert 1.0 - smooth_ramp(ramp_s - h, ramp_s) == pytest.approx(10 * (h / ramp_s) ** 3, rel=1e-3)


@pytest.mark.parametrize("order", [0.5, 1.5, 2.5])
def test_ramped_equals_gl_for_signal_zero_during_ramp(order):
    dt = 1e-3
    ramp_s = 0.3
    t = _grid(1.5, dt)
    f = np.where(t > ramp_s, (t - ramp_s) ** 3 * np.cos(t), 0.0)
    g = gl_derivative(f, order, dt, definition="gl")
    r = gl_derivative(f, order, dt, definition="ramped", ramp_s=ramp_s)
    np.testing.assert_array_equal(r, g)
    assert np.max(np.abs(g)) > 0.1


def test_startup_singularity_plain_gl_vs_caputo_and_ramped():
    """eta(t) = eta0 + eta_dot0 t + smooth: surface S = D^{a+1} eta + eta_dot + lam eta."""
    dt, alpha, lam = 1e-3, 0.5, 2.0
    t = _grid(1.0, dt)
    eta0, etad0 = 0.1, -0.2
    eta = eta0 + etad0 * t + 0.3 * np.sin(t) ** 2
    eta_dot = etad0 + 0.3 * np.sin(2 * t)
    order = alpha + 1.0
    S = {}
    for definition in DEFINITIONS:
        kw = {"initial": [eta0, etad0]} if definition == "caputo" else {}
        d = gl_derivative(eta, order, dt, definition=definition, ramp_s=0.5, **kw)
        S[definition] = d + eta_dot + lam * eta
        # the order alpha + 2 term (network input) too
        kw2 = {"initial": [eta0, etad0]} if definition == "caputo" else {}
        d2 = gl_derivative(eta, alpha + 2.0, dt, definition=definition, ramp_s=0.5, **kw2)
        S[definition + "2"] = d2
    assert abs(S["gl"][0]) > 1e3
    assert abs(S["gl2"][0]) > 1e3
    for definition in ("caputo", "ramped"):
        assert np.all(np.isfinite(S[definition]))
        assert abs(S[definition][0]) == pytest.approx(abs(etad0 + lam * eta0), abs=1e-12)
        assert np.max(np.abs(S[definition])) < 10.0
    # the alpha + 2 derivative: ramped stays moderate, caputo keeps a mild t^-alpha term
    assert np.max(np.abs(S["ramped2"])) < 100.0
    assert abs(S["caputo2"][0]) == 0.0
    assert np.max(np.abs(S["caputo2"][10:])) < 100.0
    # after the ramp, ramped and caputo describe the same signal (up to decaying memory)
    k = int(round(0.9 / dt))
    assert abs(S["ramped"][k] - S["caputo"][k]) < 0.5
