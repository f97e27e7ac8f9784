"""The adaptive laws of phi_hat (20) and chi (16): the paper's grows without bound, the remedies
(gains.adaptation = deadzone | projection | sigma) stay bounded; one hand-computed step per law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import run_variant

from nhmr_exp.model.controllers import FOSMCRBF

COARSE = ["sim.duration=100", "sim.dt=5e-3", "sim.steady_state_from=50"]


def _mu_at(res, t):
    return float(res["mu_hat"][np.searchsorted(res.time, t)])


def test_paper_law_grows_without_bound_on_a_long_horizon():
    res, _ = run_variant("fosmc_rbf", COARSE + ["gains.adaptation=paper"])
    # measured: mu_hat(20 s) = 27, mu_hat(50 s) = 522, then the y_theta singularity at 63 s
    assert _mu_at(res, 50.0) > 5.0 * _mu_at(res, 20.0)
    assert res.status == "diverged" or _mu_at(res, 99.0) > 10 * _mu_at(res, 50.0)


def test_projection_keeps_phi_hat_in_its_box():
    res, m = run_variant(
        "fosmc_rbf", COARSE + ["gains.adaptation=projection", "gains.compensator.phi_max=[0.05,0.05,0.05,0.05]"]
    )
    assert res.status == "completed"
    nu = np.hypot(res["nu1"], res["nu2"])
    # mu_hat = phi1 + ||nu|| phi2 + phi3 + phi4 <= phi_max (3 + ||nu||), up to the sensor noise (none here)
    assert np.all(res["mu_hat"] <= 0.05 * (3.0 + nu) * (1 + 1e-12))
    assert m["peak_tau"] < 5.0


def test_sigma_modification_is_bounded():
    res, m = run_variant("fosmc_rbf", COARSE + ["gains.adaptation=sigma"])
    assert res.status == "completed"
    mu, t = res["mu_hat"], res.time
    assert mu[t >= 50].max() < 1.5 * mu[t < 50].max()
    assert mu.max() < 10.0 and m["peak_tau"] < 5.0


def test_deadzone_is_bounded_at_the_control_rate():
    """At dt = 1 ms the dead zone keeps mu_hat nearly flat (measured 11.1 -> 13.8 from 50 to 100 s,
    against 40 -> 419 for the paper's law).  At dt = 5 ms the default eps = 0.05 is inside the
    sampled loop's chatter and it diverges (docs/controllers.md): eps must exceed that chatter."""
    res, m = run_variant("fosmc_rbf", ["sim.duration=100", "sim.steady_state_from=50", "gains.adaptation=deadzone"])
    assert res.status == "completed"
    assert _mu_at(res, 99.9) < 1.5 * _mu_at(res, 50.0)
    assert m["peak_tau"] < 5.0


# ---------------------------------------------------------------------------
# One update by hand
# ---------------------------------------------------------------------------

GP = np.array([1.0, 2.0, 3.0, 4.0])
PHI0 = np.array([0.1, 0.2, 0.3, 0.4])
ETA, ETA_DOT, NU = np.array([0.1, -0.2]), np.array([0.3, 0.05]), np.array([0.6, 0.8])
DT = 1e-3


def _first_step(**kw):
    ctrl = FOSMCRBF(
        k1=(3.0, 4.0), k2=(0.5, 0.25), gamma_phi=GP, phi0=PHI0, delta0=2.0, definition="ramped", rbf={"gain": 0.0}, **kw
    )
    ctrl.reset(dt=DT, n_steps=3)
    out = ctrl.step(ETA, ETA_DOT, NU)
    return ctrl, out


S = ETA_DOT + 2.0 * ETA  # the ramped GL terms are 0 at t = 0; lam = 2
NS = float(np.linalg.norm(S))
H = np.array([1.0, 1.0, 1.0, 1.0]) * np.array([1.0, math.hypot(0.6, 0.8), 1.0, 1.0])  # (15)
MU = float(H @ PHI0)
BASE = np.array([3.0, 4.0]) * S + np.array([0.5, 0.25]) * np.sign(S)
# the RBF output at k = 0 is W_hat(0)^T xi = 0


def test_one_step_paper():
    ctrl, out = _first_step(adaptation="paper")
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    np.testing.assert_allclose(ctrl.phi_hat, PHI0 + DT * GP * H * NS, rtol=1e-12)


@pytest.mark.parametrize("eps", [0.05, 10.0])
def test_one_step_deadzone(eps):
    ctrl, out = _first_step(adaptation="deadzone", deadzone=eps)
    np.testing.assert_allclose(out, BASE + MU * S / max(NS, eps), rtol=1e-12)
    expected = PHI0 + DT * GP * H * NS if NS > eps else PHI0  # frozen inside the dead zone
    np.testing.assert_allclose(ctrl.phi_hat, expected, rtol=1e-12)
    assert (NS > eps) == (eps == 0.05)


def test_one_step_projection():
    phi_max = np.array([1.0, 0.2, 1.0, 0.4])  # entries 2 and 4 start on the bound
    ctrl, out = _first_step(adaptation="projection", phi_max=phi_max)
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    np.testing.assert_allclose(ctrl.phi_hat, np.minimum(PHI0 + DT * GP * H * NS, phi_max), rtol=1e-12)
    assert ctrl.phi_hat[1] == 0.2 and ctrl.phi_hat[0] > PHI0[0]


def test_one_step_sigma():
    ctrl, out = _first_step(adaptation="sigma", sigma=0.7)
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    np.testing.assert_allclose(ctrl.phi_hat, PHI0 + DT * GP * (H * NS - 0.7 * PHI0), rtol=1e-12)


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(adaptation="leaky"), "controller.adaptation"),
        (dict(deadzone=0.0), "controller.deadzone"),
        (dict(phi_max=[1.0, -1.0, 1.0, 1.0]), "controller.phi_max"),
        (dict(phi_max=[1.0, 2.0]), "controller.phi_max"),
        (dict(sigma=float("nan")), "controller.sigma"),
        (dict(adaptation="projection", phi0=2.0, phi_max=1.0), "controller.phi0"),
    ],
)
def test_adaptation_parameters_validated(kw, key):
    with pytest.raises(ValueError, match=key):
        FOSMCRBF(**kw)
