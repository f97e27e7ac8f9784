"""Baselines: computed torque with the nominal model + PD (controller=ctc_pd) and the sliding mode
law without the network (controller=smc): hand-computed steps and closed-loop runs."""

from __future__ import annotations

import numpy as np
import pytest
from closed_loop import run_variant

from nhmr_exp.model import robot as rb
from nhmr_exp.model.controllers import CTCPD, SMC
from nhmr_exp.model.simulate import InitialCondition, SimSettings, simulate
from nhmr_exp.model.trajectories import SinusoidYTheta

ETA, ETA_DOT, NU, ACC, TH = np.array([0.1, -0.2]), np.array([0.3, 0.05]), np.array([0.6, 0.8]), (0.7, -0.3), 1.2


@pytest.mark.parametrize("reduction", rb.REDUCTIONS)
def test_ctc_step_equals_the_nominal_reduced_model_from_the_full_matrices(reduction):
    robot = rb.make_robot(reduction=reduction, mass_scale=1.5, inertia_scale=0.7, h_scale=2.0)
    assert robot.params.m == 15.0 and robot.nominal.m == 10.0 and robot.nominal.h == 0.1
    ctrl = CTCPD(kp=(25.0, 16.0), kd=(10.0, 8.0))
    ctrl.reset(dt=1e-3, n_steps=2, robot=robot)
    out = ctrl.step(ETA, ETA_DOT, NU, theta=TH, acc=ACC)
    # independent: M_bar, V_bar, F_bar of eq. (6) from M, V, F, B, P (rb.reduced_terms), nominal parameters
    red = rb.reduced_terms(np.array([0.0, 0.0, TH]), NU, robot.nominal, reduction)
    v = np.array(ACC) + np.array([10.0, 8.0]) * ETA_DOT + np.array([25.0, 16.0]) * ETA
    np.testing.assert_allclose(out, red.M_bar @ v + red.V_bar @ NU + red.F_bar, rtol=1e-12)
    # not the plant's (mismatched) parameters
    wrong = rb.reduced_terms(np.array([0.0, 0.0, TH]), NU, robot.params, reduction)
    assert not np.allclose(out, wrong.M_bar @ v + wrong.V_bar @ NU + wrong.F_bar, rtol=1e-3)


def test_ctc_with_exact_model_gives_the_linear_error_dynamics():
    """No mismatch, no payload change, no disturbance: eta_ddot + kd eta_dot + kp eta = 0, i.e. with
    kp = 25, kd = 10: eta(t) = (eta0 + (eta_dot0 + 5 eta0) t) exp(-5 t) (up to the 1 ms hold)."""
    robot = rb.make_robot(changes=[])
    traj = SinusoidYTheta()
    res = simulate(
        robot=robot,
        controller=CTCPD(),
        trajectory=traj,
        sim=SimSettings(duration=2.0),
        initial=InitialCondition(offset=(0.1, 0.05)),
    )
    assert res.status == "completed" and res.info["engine"] == "fast"
    t = res.time
    e0, ed0 = res.eta[0], res.pair("eta_dot")[0]
    expected = (e0[None] + (ed0 + 5.0 * e0)[None] * t[:, None]) * np.exp(-5.0 * t)[:, None]
    # measured 2.3e-4 (the hold adds O(dt kd) to the linear dynamics); a model off by 10 % gives more
    assert np.max(np.abs(res.eta - expected)) < 5e-3 * np.max(np.abs(e0))


def test_smc_step_is_k1_s_plus_k2_sign_s_with_no_memory():
    ctrl = SMC(lam=(2.0, 3.0), k1=(5.0, 6.0), k2=(0.5, 0.25))
    ctrl.reset(dt=1e-3, n_steps=3)
    s = ETA_DOT + np.array([2.0, 3.0]) * ETA
    expected = np.array([5.0, 6.0]) * s + np.array([0.5, 0.25]) * np.sign(s)
    for _ in range(3):  # no network, no adaptation: the same input gives the same output
        np.testing.assert_allclose(ctrl.step(ETA, ETA_DOT, NU), expected, rtol=1e-14)
    assert ctrl.rbf.n_nodes == 0
    np.testing.assert_array_equal(ctrl.log["w_hat_norm"], 0.0)


@pytest.mark.parametrize("controller", ["smc", "ctc_pd"])
def test_baseline_tracks_the_paper_scenario_in_both_loops(controller):
    (rf, mf), (rr, mr) = (
        run_variant(controller, [f"sim.engine={e}", "sim.duration=10", "sim.steady_state_from=5"])
        for e in ("fast", "reference")
    )
    assert rf.info["engine"] == "fast" and rr.info["engine"] == "reference"
    assert rf.status == rr.status == "completed"
    assert np.max(np.abs(rf.eta[rf.time >= 5.0])) < 0.1
    for k in rr.signals:
        scale = max(np.max(np.abs(rr[k])), 1e-12)
        assert np.max(np.abs(rf[k] - rr[k])) <= 1e-9 * scale, k
    assert mf["peak_tau"] < 5.0


def test_ctc_needs_the_robot_and_validates_gains():
    with pytest.raises(ValueError, match="robot="):
        CTCPD().reset(dt=1e-3, n_steps=2)
    with pytest.raises(ValueError, match="controller.kp"):
        CTCPD(kp=(0.0, 1.0))
    with pytest.raises(ValueError, match="controller.kd"):
        CTCPD(kd=-1.0)
