"""Tests of nhmr_exp.model.robot: Properties 1 and 2, closed forms, physical consistency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhmr_exp.model import robot as rb

REDUCTIONS = rb.REDUCTIONS

#: default parameters (h = 0.1 != 0) and a second, deliberately odd, set
PARAM_SETS = {
    "default": rb.RobotParams(),
    "odd": rb.RobotParams(
        m=7.3, inertia=2.1, r=0.08, b=0.27, h=0.23, friction_viscous=0.03, friction_coulomb=0.2, friction_eps=0.05
    ),
}


def _random_states(rng, n, reduction, *, sin_min=0.2):
    """n random (q, nu) pairs; theta keeps |sin theta| >= sin_min (y_theta singularity)."""
    out = []
    while len(out) < n:
        th = rng.uniform(-math.pi, math.pi)
        if abs(math.sin(th)) < sin_min:
            continue
        q = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), th])
        nu = rng.uniform(-2.0, 2.0, size=2)
        out.append((q, nu))
    return out


def _mbar(q, nu, p, reduction):
    return rb.reduced_terms(q, nu, p, reduction).M_bar


def _mbar_dot_fd(q, nu, p, reduction, eps=1e-6):
    """dM_bar/dt by central differences along q(t + e) = q + e q_dot, q_dot = P nu."""
    qd = rb.qdot_from_nu(q, nu, reduction)
    return (_mbar(q + eps * qd, nu, p, reduction) - _mbar(q - eps * qd, nu, p, reduction)) / (2 * eps)


# ---------------------------------------------------------------------------
# Property 1 and 2
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("pname", sorted(PARAM_SETS))
@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_property1_mbar_symmetric_positive_definite(reduction, pname):
    p = PARAM_SETS[pname]
    rng = np.random.default_rng(101)
    for q, nu in _random_states(rng, 300, reduction):
        M = _mbar(q, nu, p, reduction)
        assert M.shape == (2, 2)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 0.0
        # bounded below by the smaller of m and I (M_bar = diag(m / sin^2, I) or diag(m, I))
        assert eig.min() >= min(p.m, p.inertia) * (1 - 1e-12)
        # the full 3x3 M is positive definite too (I about the axle > m h^2 here)
        assert np.linalg.eigvalsh(rb.inertia_matrix(q, p)).min() > 0.0


@pytest.mark.parametrize("pname", sorted(PARAM_SETS))
@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_property2_skew_symmetry_finite_differences(reduction, pname):
    p = PARAM_SETS[pname]
    assert p.h > 0
    rng = np.random.default_rng(202)
    worst = 0.0
    for q, nu in _random_states(rng, 300, reduction):
        red = rb.reduced_terms(q, nu, p, reduction)
        Md = _mbar_dot_fd(q, nu, p, reduction)
        N = Md - 2.0 * red.V_bar
        scale = np.linalg.norm(Md) + 2.0 * np.linalg.norm(red.V_bar)
        assert scale > 0
        for _ in range(5):
            v = rng.standard_normal(2)
            rel = abs(v @ N @ v) / (v @ v * scale)
            worst = max(worst, rel)
        # the skew-symmetric form itself: N + N^T = 0
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * scale)
    assert worst < 1e-6


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_property2_fd_mbar_dot_is_not_trivial(reduction):
    """Guard: the finite-difference M_bar_dot matches the closed form (so the
    Property 2 test really exercises it)."""
    p = PARAM_SETS["default"]
    rng = np.random.default_rng(7)
    for q, nu in _random_states(rng, 50, reduction):
        Md = _mbar_dot_fd(q, nu, p, reduction)
        th, thd = q[2], nu[1]
        if reduction == "y_theta":
            exact = np.diag([-2.0 * p.m * math.cos(th) * thd / math.sin(th) ** 3, 0.0])
        else:
            exact = np.zeros((2, 2))
        np.testing.assert_allclose(Md, exact, rtol=1e-7, atol=1e-7 * (1 + np.abs(exact).max()))


def _vbar_printed(q, nu, p, reduction):
    P = rb.reduction_matrix(q, reduction)
    qd = P @ nu
    Pd = rb.reduction_matrix_dot(q, qd, reduction)
    M = rb.inertia_matrix(q, p)
    return P.T @ M @ Pd + P.T @ rb.coriolis_printed(q, qd, p) @ P


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_printed_coriolis_breaks_property2(reduction):
    p = PARAM_SETS["default"]
    rng = np.random.default_rng(303)
    v = np.array([1.0, 1.0]) / math.sqrt(2.0)
    n_checked = 0
    for q, nu in _random_states(rng, 400, reduction, sin_min=0.5):
        if abs(math.cos(q[2])) < 0.3 or abs(nu[1]) < 0.2:
            continue
        n_checked += 1
        Md = _mbar_dot_fd(q, nu, p, reduction)
        Vp = _vbar_printed(q, nu, p, reduction)
        scale = np.linalg.norm(Md) + 2.0 * np.linalg.norm(Vp)
        rel = abs(v @ (Md - 2.0 * Vp) @ v) / scale
        assert rel > 1e-3, (q, nu, rel)
        # closed form of the defect: v^T (M_bar_dot - 2 V_bar) v = 4 m h thd cos^2 v1 v2 (/ sin)
        g = 1.0 / math.sin(q[2]) if reduction == "y_theta" else 1.0
        expected = 4.0 * p.m * p.h * nu[1] * math.cos(q[2]) ** 2 * g * v[0] * v[1]
        assert v @ (Md - 2.0 * Vp) @ v == pytest.approx(expected, rel=1e-6)
    assert n_checked > 50


def test_printed_coriolis_differs_only_in_v13():
    p = PARAM_SETS["default"]
    q = np.array([0.3, -0.2, 0.7])
    qd = np.array([0.1, 0.2, 0.9])
    V, Vp = rb.coriolis_matrix(q, qd, p), rb.coriolis_printed(q, qd, p)
    diff = V - Vp
    assert diff[0, 2] == pytest.approx(2.0 * p.m * p.h * math.cos(q[2]) * qd[2])
    diff[0, 2] = 0.0
    assert np.all(diff == 0.0)


# ---------------------------------------------------------------------------
# Closed forms and fast paths
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("pname", sorted(PARAM_SETS))
@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_reduced_terms_equal_closed_form(reduction, pname):
    p = PARAM_SETS[pname]
    rng = np.random.default_rng(404)
    for q, nu in _random_states(rng, 200, reduction):
        red = rb.reduced_terms(q, nu, p, reduction)
        M_cf, V_cf = rb.reduced_closed_form(q, nu, p, reduction)
        np.testing.assert_allclose(red.M_bar, M_cf, rtol=1e-12, atol=1e-12 * np.abs(M_cf).max())
        np.testing.assert_allclose(red.V_bar, V_cf, rtol=1e-12, atol=1e-12 * (1 + np.abs(V_cf).max()))
        np.testing.assert_allclose(red.PtB, rb.input_gain(q[2], p, reduction), rtol=1e-12)


@pytest.mark.parametrize("pname", sorted(PARAM_SETS))
@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_rhs_equals_reference(reduction, pname):
    p = PARAM_SETS[pname]
    rng = np.random.default_rng(505)
    for q, nu in _random_states(rng, 200, reduction):
        z = np.concatenate([q, [rng.uniform(-5, 5)], nu])
        tau = rng.uniform(-3, 3, size=2)
        td = rng.uniform(-2, 2, size=3)
        fast = rb.rhs(0.0, z, tau, p, reduction, td)
        ref = rb.rhs_reference(0.0, z, tau, p, reduction, td)
        assert fast.shape == (6,)
        np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-10 * (1 + np.abs(ref).max()))


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_input_gain_wheel_torques_and_constraint(reduction):
    p = PARAM_SETS["odd"]
    rng = np.random.default_rng(606)
    for q, _ in _random_states(rng, 200, reduction):
        P = rb.reduction_matrix(q, reduction)
        B = rb.input_matrix(q, p)
        A = rb.constraint_matrix(q)
        G = rb.input_gain(q[2], p, reduction)
        np.testing.assert_allclose(G, P.T @ B, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P.T @ A.T, 0.0, atol=1e-14)
        tau = rng.uniform(-5, 5, size=2)
        np.testing.assert_allclose(rb.wheel_torques(G @ tau, q[2], p, reduction), tau, rtol=1e-12, atol=1e-12)
        tau_bar = rng.uniform(-50, 50, size=2)
        np.testing.assert_allclose(G @ rb.wheel_torques(tau_bar, q[2], p, reduction), tau_bar, rtol=1e-12, atol=1e-11)


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_reduction_matrix_dot_finite_differences(reduction):
    rng = np.random.default_rng(707)
    eps = 1e-6
    for q, nu in _random_states(rng, 100, reduction):
        qd = rb.qdot_from_nu(q, nu, reduction)
        fd = (rb.reduction_matrix(q + eps * qd, reduction) - rb.reduction_matrix(q - eps * qd, reduction)) / (2 * eps)
        np.testing.assert_allclose(rb.reduction_matrix_dot(q, qd, reduction), fd, rtol=1e-6, atol=1e-7)
        # q_dot = P nu satisfies the constraint (2)
        assert abs((rb.constraint_matrix(q) @ qd)[0]) < 1e-13 * (1 + np.abs(qd).max())


def test_wheel_friction_bound_and_odd():
    p = PARAM_SETS["odd"]
    rng = np.random.default_rng(808)
    for q, nu in _random_states(rng, 100, "v_omega"):
        qd = rb.qdot_from_nu(q, nu, "v_omega")
        f = rb.wheel_friction(q, qd, p)
        w = np.array(rb.wheel_speeds(q, qd, p))
        assert np.all(np.abs(f) <= p.friction_coulomb + p.friction_viscous * np.abs(w) + 1e-15)
        np.testing.assert_allclose(rb.wheel_friction(q, -qd, p), -f, rtol=1e-14)


def test_invalid_robot_parameters_name_the_key():
    with pytest.raises(ValueError, match="robot.m"):
        rb.RobotParams(m=0.0)
    with pytest.raises(ValueError, match="robot.h"):
        rb.RobotParams(h=-0.1)
    with pytest.raises(ValueError, match="robot.reduction"):
        rb.Robot(reduction="xy")
    with pytest.raises(ValueError, match=r"robot.changes\[1\]"):
        rb.make_robot(changes=[{"time": 2.0, "m": 12.0}, {"time": 1.0, "m": 11.0}])


def test_params_at_applies_changes_in_order():
    robot = rb.make_robot(m=10.0, changes=[{"time": 1.0, "m": 12.0}, {"time": 2.0, "h": 0.0}])
    assert robot.params_at(0.5).m == 10.0
    assert robot.params_at(1.0).m == 12.0 and robot.params_at(1.0).h == 0.1
    assert robot.params_at(3.0).m == 12.0 and robot.params_at(3.0).h == 0.0


# ---------------------------------------------------------------------------
# Physical consistency: both reductions describe the same motion
# ---------------------------------------------------------------------------


def _torque(t):
    return np.array([0.3 * math.sin(t) + 0.1, 0.2 * math.cos(t)])


def _dist(t):
    return np.array([0.4 * math.sin(2.0 * t), -0.3 * math.cos(1.3 * t), 0.05 * math.sin(0.7 * t)])


def _integrate_open_loop(z0, p, reduction, T, h, torque=_torque, dist=_dist):
    z = z0.copy()
    n = int(round(T / h))
    out = [z.copy()]
    for k in range(n):
        t = k * h
        f = lambda tt, zz: rb.rhs(tt, zz, torque(tt), p, reduction, dist(tt))  # noqa: E731
        k1 = f(t, z)
        k2 = f(t + h / 2, z + h / 2 * k1)
        k3 = f(t + h / 2, z + h / 2 * k2)
        k4 = f(t + h, z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z.copy())
    return np.array(out)


def test_both_reductions_give_the_same_motion():
    p = PARAM_SETS["default"]
    th0, u0, w0 = 1.2, 0.4, -0.3
    z_yt = np.array([0.5, -0.2, th0, 0.0, u0 * math.sin(th0), w0])
    z_vo = np.array([0.5, -0.2, th0, 0.0, u0, w0])
    a = _integrate_open_loop(z_yt, p, "y_theta", 1.0, 1e-3)
    b = _integrate_open_loop(z_vo, p, "v_omega", 1.0, 1e-3)
    assert np.min(np.abs(np.sin(a[:, 2]))) > 0.3  # far from the y_theta singularity
    # the robot actually moves and turns
    assert np.ptp(a[:, 0]) > 0.1 and np.ptp(a[:, 2]) > 0.1
    np.testing.assert_allclose(a[:, :4], b[:, :4], rtol=0, atol=1e-8)
    # reduced velocities are related by nu1 = u sin(theta) (y_theta) and nu1 = u (v_omega)
    np.testing.assert_allclose(a[:, 4], b[:, 4] * np.sin(b[:, 2]), atol=1e-8)
    np.testing.assert_allclose(a[:, 5], b[:, 5], atol=1e-8)


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_kinetic_energy_conserved_without_torque_friction_disturbance(reduction):
    """Skew-symmetry (Property 2) implies d/dt (nu^T M_bar nu / 2) = nu^T (P^T B tau - F_bar - tau_d)."""
    p = rb.RobotParams(friction_viscous=0.0, friction_coulomb=0.0, h=0.2)
    th0 = 1.1
    u0 = 0.8
    nu1 = u0 * math.sin(th0) if reduction == "y_theta" else u0
    z0 = np.array([0.0, 0.0, th0, 0.0, nu1, 0.5])
    zero2 = lambda t: np.zeros(2)  # noqa: E731
    zero3 = lambda t: np.zeros(3)  # noqa: E731
    traj = _integrate_open_loop(z0, p, reduction, 1.0, 1e-3, torque=zero2, dist=zero3)

    def energy(z):
        M = rb.reduced_terms(z[:3], z[4:], p, reduction).M_bar
        return 0.5 * z[4:] @ M @ z[4:]

    e = np.array([energy(z) for z in traj[::50]])
    assert np.ptp(traj[:, 2]) > 0.3
    np.testing.assert_allclose(e, e[0], rtol=1e-9)


def test_nonholonomic_constraint_along_closed_loop_run():
    from nhmr_exp.model.controllers import FOSMCRBF
    from nhmr_exp.model.simulate import SimSettings, simulate
    from nhmr_exp.model.trajectories import FigureEight, SinusoidYTheta

    for reduction, traj in (("y_theta", SinusoidYTheta()), ("v_omega", FigureEight())):
        robot = rb.make_robot(reduction=reduction)
        res = simulate(robot=robot, controller=FOSMCRBF(), trajectory=traj, sim=SimSettings(dt=1e-3, duration=1.0))
        assert res.status == "completed"
        th = res["theta"]
        resid = []
        for k in range(len(th)):
            q = np.array([res["x"][k], res["y"][k], th[k]])
            qd = rb.qdot_from_nu(q, np.array([res["nu1"][k], res["nu2"][k]]), reduction)
            resid.append(-qd[0] * math.sin(th[k]) + qd[1] * math.cos(th[k]))
        assert np.max(np.abs(resid)) < 1e-12
        # the integrated positions obey it too (midpoint rule on the recorded grid)
        dx, dy = np.diff(res["x"]), np.diff(res["y"])
        thm = 0.5 * (th[1:] + th[:-1])
        speed = np.hypot(dx, dy) / res.dt
        lateral = np.abs(-dx * np.sin(thm) + dy * np.cos(thm)) / res.dt
        assert np.max(lateral) < 1e-5 * (1.0 + np.max(speed))
