"""The adaptive laws of W_hat (19), phi_hat (20) and chi (16): the paper's grows without bound, the
remedies (gains.adaptation = emod | sigma | projection | deadzone) stay bounded; one hand-computed
step per law, on phi_hat and on W_hat."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop import run_variant

from nhmr_exp.model.controllers import FOSMCRBF, SMCRBF
from nhmr_exp.model.controllers.law import PROJ_TOL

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
        "fosmc_rbf", COARSE + ["gains.adaptation=projection", "gains.bounded.phi_max=[0.05,0.05,0.05,0.05]"]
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
    phi_max = np.array([1.0, 0.2, 1.0, 1.0])  # entry 2 starts on the bound
    ctrl, out = _first_step(adaptation="deadzone", deadzone=eps, phi_max=phi_max)
    np.testing.assert_allclose(out, BASE + MU * S / max(NS, eps), rtol=1e-12)
    # frozen inside the dead zone, clipped to [0, phi_max] outside
    expected = np.minimum(PHI0 + DT * GP * H * NS, phi_max) if NS > eps else PHI0
    np.testing.assert_allclose(ctrl.phi_hat, expected, rtol=1e-12)
    assert (NS > eps) == (eps == 0.05)


def test_one_step_projection():
    # entry 1 well inside, entry 2 on the bound, entry 4 in the band where the smooth operator bends
    phi_max = np.array([1.0, 0.2, 1.0, 0.41])
    ctrl, out = _first_step(adaptation="projection", phi_max=phi_max)
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    y = GP * H * NS
    f = ((1 + PROJ_TOL) * PHI0**2 - phi_max**2) / (PROJ_TOL * phi_max**2)
    y = np.where(f > 0, y * (1 - np.minimum(f, 1.0)), y)  # Lavretsky & Wise's operator, per entry
    expected = np.clip(PHI0 + DT * y, 0.0, phi_max)
    np.testing.assert_allclose(ctrl.phi_hat, expected, rtol=1e-12)
    assert ctrl.phi_hat[1] == 0.2 and ctrl.phi_hat[0] > PHI0[0]
    assert PHI0[3] < ctrl.phi_hat[3] < PHI0[3] + DT * GP[3] * H[3] * NS  # bent, not stopped


def test_one_step_sigma():
    ctrl, out = _first_step(adaptation="sigma", sigma_phi=0.7)
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    np.testing.assert_allclose(ctrl.phi_hat, PHI0 + DT * GP * (H * NS - 0.7 * PHI0), rtol=1e-12)


def test_one_step_emod():
    ctrl, out = _first_step(adaptation="emod", kappa_phi=0.7)
    np.testing.assert_allclose(out, BASE + MU**2 * S / (MU * NS + 2.0), rtol=1e-12)
    np.testing.assert_allclose(ctrl.phi_hat, PHI0 + DT * GP * (H * NS - 0.7 * NS * PHI0), rtol=1e-12)


# ---------------------------------------------------------------------------
# One update of W_hat (19) by hand, from a non-zero W_hat(0)
# ---------------------------------------------------------------------------

GW = 40.0
S_INT = ETA_DOT + 2.0 * ETA  # integer surface, lam = 2


def _w_step(w0, **kw):
    ctrl = SMCRBF(k1=(3.0, 4.0), k2=(0.5, 0.25), rbf={"gain": GW, "n_nodes": 5}, **kw)
    ctrl.reset(dt=DT, n_steps=3)
    ctrl.compiled_law().w_hat[:] = w0
    xi = ctrl.rbf.features(np.concatenate([ETA, ETA_DOT]))
    out = ctrl.step(ETA, ETA_DOT, NU)
    np.testing.assert_allclose(out, xi @ w0 + np.array([3.0, 4.0]) * S_INT + np.array([0.5, 0.25]) * np.sign(S_INT))
    return ctrl.compiled_law().w_hat.copy(), xi


W0 = np.arange(10.0).reshape(5, 2) / 10.0 - 0.3


def test_w_step_paper_and_leakage():
    ns = float(np.linalg.norm(S_INT))
    w, xi = _w_step(W0, adaptation="paper")
    np.testing.assert_allclose(w, W0 + DT * GW * np.outer(xi, S_INT), rtol=1e-12)
    w, xi = _w_step(W0, adaptation="sigma", sigma_w=0.3)
    np.testing.assert_allclose(w, W0 + DT * GW * (np.outer(xi, S_INT) - 0.3 * W0), rtol=1e-12)
    w, xi = _w_step(W0, adaptation="emod", kappa_w=0.3)
    np.testing.assert_allclose(w, W0 + DT * GW * (np.outer(xi, S_INT) - 0.3 * ns * W0), rtol=1e-12)


@pytest.mark.parametrize("eps", [0.05, 10.0])
def test_w_step_deadzone(eps):
    w, xi = _w_step(W0, adaptation="deadzone", deadzone=eps)
    frozen = float(np.linalg.norm(S_INT)) <= eps
    np.testing.assert_allclose(w, W0 if frozen else W0 + DT * GW * np.outer(xi, S_INT), rtol=1e-12)


def test_w_step_projection_bends_then_clips():
    w_dir = np.outer(np.ones(5), S_INT)  # <W0, xi S^T> > 0: the update points outwards
    norm = np.linalg.norm(w_dir)
    w_max = 2.0
    w0 = w_dir / norm * (0.98 * w_max)  # inside the band (w_max / sqrt(1 + PROJ_TOL), w_max)
    w, xi = _w_step(w0, adaptation="projection", w_max=w_max)
    y = np.outer(xi, S_INT)
    f = ((1 + PROJ_TOL) * np.sum(w0**2) - w_max**2) / (PROJ_TOL * w_max**2)
    assert 0 < f < 1
    expected = w0 + DT * GW * (y - f * np.sum(w0 * y) / np.sum(w0**2) * w0)
    np.testing.assert_allclose(w, expected, rtol=1e-12)
    # a step that would leave the ball ends on its boundary (hard clip)
    ctrl = SMCRBF(rbf={"gain": 1e6, "n_nodes": 5}, adaptation="projection", w_max=w_max)
    ctrl.reset(dt=DT, n_steps=3)
    ctrl.step(ETA, ETA_DOT, NU)
    assert np.linalg.norm(ctrl.compiled_law().w_hat) == pytest.approx(w_max, rel=1e-12)


def test_sigma_refused_where_the_euler_step_is_unstable():
    ctrl = SMCRBF(rbf={"gain": 50.0}, adaptation="sigma", sigma_w=50.0)  # 1e-3 * 50 * 50 = 2.5
    with pytest.raises(ValueError, match=r"controller\.sigma_w=50\.0: the Euler step needs dt\*gamma\*sigma < 2"):
        ctrl.reset(dt=1e-3, n_steps=3)
    ctrl.check_settings(dt=1e-4, duration=1.0)  # 0.25: fine
    fo = FOSMCRBF(adaptation="sigma", sigma_phi=500.0, gamma_phi=5.0)
    with pytest.raises(ValueError, match=r"controller\.sigma_phi=500\.0"):
        fo.check_settings(dt=1e-3, duration=1.0)
    SMCRBF(rbf={"gain": 50.0}, adaptation="paper", sigma_w=50.0).check_settings(dt=1e-3, duration=1.0)


def test_paper_law_warns_past_the_paper_horizon():
    assert FOSMCRBF().long_run_warning(20.0) is None
    assert FOSMCRBF(adaptation="sigma").long_run_warning(3600.0) is None
    msg = FOSMCRBF().long_run_warning(200.0)
    assert msg is not None and "gains.adaptation=paper" in msg and "diverges at t = " in msg
    assert "use gains.adaptation=" in msg and "\n" not in msg


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(adaptation="leaky"), "controller.adaptation"),
        (dict(deadzone=0.0), "controller.deadzone"),
        (dict(deadzone=-1.0), "controller.deadzone"),
        (dict(phi_max=[1.0, -1.0, 1.0, 1.0]), "controller.phi_max"),
        (dict(phi_max=[1.0, 2.0]), "controller.phi_max"),
        (dict(phi_max=0.0), "controller.phi_max"),
        (dict(sigma_phi=float("nan")), "controller.sigma_phi"),
        (dict(sigma_phi=0.0), "controller.sigma_phi"),
        (dict(sigma_w=-1e-3), "controller.sigma_w"),
        (dict(kappa_w=0.0), "controller.kappa_w"),
        (dict(kappa_phi=-0.3), "controller.kappa_phi"),
        (dict(w_max=0.0), "controller.w_max"),
        (dict(w_max=float("inf")), "controller.w_max"),
        (dict(adaptation="projection", phi0=2.0, phi_max=1.0), "controller.phi0"),
        (dict(adaptation="deadzone", phi0=2.0, phi_max=1.0), "controller.phi0"),
    ],
)
def test_adaptation_parameters_validated(kw, key):
    with pytest.raises(ValueError, match=key):
        FOSMCRBF(**kw)


# ---------------------------------------------------------------------------
# Which studies use which law
# ---------------------------------------------------------------------------


def _compose(overrides):
    from nhmr_exp import compose

    return compose(overrides)


@pytest.mark.parametrize("bundle", ["cartesian", "implementation", "fair_eval", "fair_tune"])
def test_long_run_studies_use_the_recommended_law(bundle):
    from nhmr_exp.model.controllers.base import RECOMMENDED_ADAPTATION

    cfg = _compose([f"experiment={bundle}"])
    assert cfg.gains.adaptation == RECOMMENDED_ADAPTATION
    assert cfg.controller.adaptation == RECOMMENDED_ADAPTATION


@pytest.mark.parametrize("bundle", [None, "paper_table1", "definitions", "robustness", "alpha_sweep", "nodes_sweep"])
def test_the_paper_studies_keep_the_paper_law(bundle):
    cfg = _compose([f"experiment={bundle}"] if bundle else [])
    assert cfg.gains.adaptation == "paper"


@pytest.mark.parametrize("ctrl", ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf"])
def test_every_rbf_controller_gets_the_law_and_its_parameters(ctrl):
    from nhmr_exp.experiment import build

    cfg = _compose([f"controller={ctrl}", "gains.adaptation=projection", "gains.bounded.w_max=12.5"])
    c = build(cfg).controller
    assert c.adaptation == "projection" and c.w_max == 12.5


def test_long_horizon_bundle_runs_every_law():
    from nhmr_exp.model.controllers.base import ADAPTATIONS

    cfg = _compose(["experiment=long_horizon"])
    assert sorted(cfg.batch.axes["gains.adaptation"]) == sorted(ADAPTATIONS)
    assert cfg.sim.duration == 3600.0


@pytest.mark.parametrize("law", ["emod", "sigma", "projection", "deadzone"])
def test_compiled_loop_runs_the_same_law_as_the_reference(law):
    """The kernel inlines law_step: both engines give the same adaptive states (a stale numba
    cache of the kernel would not)."""
    extra = [
        "sim.duration=1",
        f"gains.adaptation={law}",
        "gains.bounded.w_max=0.5",  # the projection and the clip act within the second
        "gains.bounded.phi_max=0.02",
        "gains.bounded.deadzone=0.02",
    ]
    fast, _ = run_variant("fosmc_rbf", extra + ["sim.engine=fast"])
    ref, _ = run_variant("fosmc_rbf", extra + ["sim.engine=reference"])
    for name in ("w_hat_norm", "mu_hat", "tau_right"):
        np.testing.assert_allclose(fast[name], ref[name], rtol=1e-9, atol=1e-12)
    if law in ("projection", "deadzone"):
        assert fast["w_hat_norm"].max() <= 0.5 * (1 + 1e-12) and fast["w_hat_norm"].max() > 0.45


def test_long_run_warning_only_for_a_controller_that_adapts():
    from nhmr_exp.model.controllers import SMC

    assert FOSMCRBF(adaptation="paper").long_run_warning(100.0) is not None
    assert FOSMCRBF(adaptation="sigma").long_run_warning(100.0) is None
    assert SMC().long_run_warning(100.0) is None  # no network, no compensator: nothing to bound
