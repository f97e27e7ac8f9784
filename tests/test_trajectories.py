"""Tests of nhmr_exp.model.trajectories: analytic derivatives, geometry, arc length."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from nhmr_exp.model.trajectories import Circle, FigureEight, SinusoidYTheta

TRAJECTORIES = {
    "sinusoid": SinusoidYTheta(),
    "sinusoid_odd": SinusoidYTheta(
        y0=0.3, a_y=0.7, w_y=1.3, phi_y=0.4, theta0=2.0, a_theta=0.3, w_theta=0.9, phi_theta=-1.0
    ),
    "circle": Circle(radius=1.5, omega=0.4, theta0=0.2),
    "circle_cw": Circle(radius=0.8, omega=-0.7),
    "figure8": FigureEight(),
    "figure8_fast": FigureEight(a=0.6, omega=1.1),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_derivatives_match_central_differences(name):
    traj = TRAJECTORIES[name]
    t = np.linspace(0.5, 20.0, 196)  # spacing 0.1 s
    h = 1e-5
    vd, vdd, vddd = traj.evaluate(t)
    assert vd.shape == vdd.shape == vddd.shape == (t.size, 2)
    vp, vpd, _ = traj.evaluate(t + h)
    vm, vmd, _ = traj.evaluate(t - h)
    np.testing.assert_allclose((vp - vm) / (2 * h), vdd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose((vpd - vmd) / (2 * h), vddd, rtol=1e-6, atol=1e-7)


def test_sinusoid_defaults_stay_far_from_singularity():
    traj = SinusoidYTheta()
    assert traj.reduction == "y_theta"
    m = traj.min_abs_sin_theta(60.0)
    assert m > 0.9
    assert m == pytest.approx(math.cos(0.4), rel=1e-4)
    # a reference through theta = 0 is detected
    bad = SinusoidYTheta(theta0=0.3, a_theta=0.6)
    assert bad.min_abs_sin_theta(20.0) < 0.05


def test_sinusoid_closed_form_values():
    traj = SinusoidYTheta(y0=0.5, a_y=2.0, w_y=0.5, phi_y=0.1, theta0=1.5, a_theta=0.2, w_theta=2.0)
    vd, vdd, vddd = traj.evaluate(np.array([0.0, 1.0]))
    assert vd[1, 0] == pytest.approx(0.5 + 2.0 * math.sin(0.6))
    assert vd[1, 1] == pytest.approx(1.5 + 0.2 * math.sin(2.0))
    assert vdd[0, 0] == pytest.approx(2.0 * 0.5 * math.cos(0.1))
    assert vddd[1, 1] == pytest.approx(-0.2 * 4.0 * math.sin(2.0))


@pytest.mark.parametrize("radius, omega, theta0", [(1.0, 0.5, 0.0), (2.5, -0.3, 1.0)])
def test_circle_consistent(radius, omega, theta0):
    traj = Circle(radius=radius, omega=omega, theta0=theta0)
    assert traj.reduction == "v_omega"
    t = np.linspace(0.0, 30.0, 3001)
    vd, vdd, vddd = traj.evaluate(t)
    np.testing.assert_allclose(vd[:, 0], radius * abs(omega) * t, rtol=1e-14)
    np.testing.assert_allclose(vd[:, 1], theta0 + omega * t, rtol=1e-14)
    np.testing.assert_allclose(vdd, np.broadcast_to([radius * abs(omega), omega], vdd.shape))
    np.testing.assert_array_equal(vddd, 0.0)
    # curvature theta_dot / s_dot = +-1/R, and the integrated path closes on a circle of radius R
    np.testing.assert_allclose(np.abs(vdd[:, 1] / vdd[:, 0]), 1.0 / radius)
    dt = t[1] - t[0]
    th = vd[:, 1]
    thm = 0.5 * (th[1:] + th[:-1])
    speed = vdd[0, 0]
    x = np.concatenate([[0.0], np.cumsum(speed * np.cos(thm) * dt)])
    y = np.concatenate([[0.0], np.cumsum(speed * np.sin(thm) * dt)])
    # centre of the circle at the start point, offset by R to the left/right of the heading
    sgn = math.copysign(1.0, omega)
    cx, cy = -sgn * radius * math.sin(theta0), sgn * radius * math.cos(theta0)
    np.testing.assert_allclose(np.hypot(x - cx, y - cy), radius, rtol=1e-4)


def test_circle_and_figure_eight_errors():
    with pytest.raises(ValueError, match="trajectory.radius"):
        Circle(radius=0.0)
    with pytest.raises(ValueError, match="trajectory.omega"):
        Circle(omega=0.0)
    with pytest.raises(ValueError, match="trajectory.a"):
        FigureEight(a=-1.0)
    with pytest.raises(ValueError, match="trajectory.y0"):
        SinusoidYTheta(y0=float("inf"))


def _fe_velocity(traj, t):
    a, w = traj.a, traj.omega
    return a * w * np.cos(w * t), a * w * np.cos(2 * w * t)


@pytest.mark.parametrize("name", ["figure8", "figure8_fast"])
def test_figure_eight_arc_length_and_heading(name):
    traj = TRAJECTORIES[name]
    t = np.arange(0, 30001) * 1e-3  # the simulation's grid: 30 s at 1 ms
    vd, vdd, _ = traj.evaluate(t)
    speed = lambda s: float(np.hypot(*_fe_velocity(traj, s)))  # noqa: E731
    for k in (0, 1, 1000, 7777, 15000, 30000):
        exact = quad(speed, 0.0, t[k], limit=400, epsabs=1e-12, epsrel=1e-12)[0]
        assert vd[k, 0] == pytest.approx(exact, rel=1e-10, abs=1e-12)
    # speed and heading: theta_d is the direction of the velocity of the path
    xd, yd = _fe_velocity(traj, t)
    np.testing.assert_allclose(vdd[:, 0], np.hypot(xd, yd), rtol=1e-13)
    np.testing.assert_allclose(np.cos(vd[:, 1]), xd / np.hypot(xd, yd), atol=1e-12)
    np.testing.assert_allclose(np.sin(vd[:, 1]), yd / np.hypot(xd, yd), atol=1e-12)
    # the path itself: x = a sin(w t), y = a/2 sin(2 w t); finite-difference direction
    a, w = traj.a, traj.omega
    tm = t[:-1] + 0.5e-3
    dx = np.diff(a * np.sin(w * t))
    dy = np.diff(0.5 * a * np.sin(2 * w * t))
    heading_mid = np.arctan2(dy, dx)
    vmid, _, _ = traj.evaluate(tm)
    np.testing.assert_allclose(np.cos(vmid[:, 1] - heading_mid), 1.0, atol=1e-9)
    # continuous heading, starting at pi/4 (the velocity at t = 0 is along [1, 1])
    assert vd[0, 1] == pytest.approx(math.pi / 4)
    assert np.max(np.abs(np.diff(vd[:, 1]))) < 0.05
    # the arc length is increasing
    assert np.all(np.diff(vd[:, 0]) > 0)


def test_figure_eight_heading_independent_of_sampling():
    traj = FigureEight()
    T = math.pi / traj.omega  # half a period: the heading is -5 pi/4 on the continuous branch
    fine = traj.evaluate(np.linspace(0.0, T, 1001))[0][-1, 1]
    single = traj.evaluate(np.array([T]))[0][0, 1]
    coarse = traj.evaluate(np.array([0.0, T]))[0][-1, 1]
    assert fine == pytest.approx(-1.25 * math.pi)
    assert single == pytest.approx(fine, abs=1e-9)
    assert coarse == pytest.approx(fine, abs=1e-9)


def test_figure_eight_arc_length_at_sparse_times():
    traj = FigureEight()
    speed = lambda s: float(np.hypot(*_fe_velocity(traj, s)))  # noqa: E731
    times = np.array([5.0, 10.0, 20.0])
    vd = traj.evaluate(times)[0]
    for k, tk in enumerate(times):
        exact = quad(speed, 0.0, tk, limit=400, epsabs=1e-12, epsrel=1e-12)[0]
        assert vd[k, 0] == pytest.approx(exact, rel=1e-9)
