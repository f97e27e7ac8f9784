"""Reference trajectories v_d(t) with analytic first and second derivatives.

A trajectory is expressed in the reduced coordinates of one reduction (its
``reduction`` attribute): ``[y_d, theta_d]`` for ``y_theta``,
``[s_d, theta_d]`` for ``v_omega`` (``s`` the travelled arc length).
:meth:`Trajectory.evaluate` is vectorised: the simulation precomputes the
reference on its whole time grid once.
"""

from __future__ import annotations

import math

import numpy as np


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r}: must be a finite number")
    return value


def _positive(name: str, value: float) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise ValueError(f"{name}={value!r}: must be > 0")
    return value


class Trajectory:
    """Base class: subclasses set ``reduction`` and implement :meth:`evaluate`."""

    reduction: str = "y_theta"

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``v_d, v_d_dot, v_d_ddot`` at times ``t`` [s], each (len(t), 2)."""
        raise NotImplementedError

    #: samples per chunk of :meth:`min_abs_sin_theta` (bounds its memory, ~1 MB per array)
    check_chunk: int = 1 << 16

    def min_abs_sin_theta(self, duration: float, dt: float = 1e-3) -> float:
        """Smallest |sin theta_d| over [0, duration] on the grid of step ``dt``
        (singularity check for y_theta).

        Evaluated chunk by chunk (:attr:`check_chunk` samples at a time), so the
        memory does not grow with the horizon; the points are those of
        ``np.linspace(0, duration, n)``, ``n = max(int(duration / dt) + 1, 2)``.
        """
        n = max(int(duration / dt) + 1, 2)
        step = duration / (n - 1)
        smin = math.inf
        for k0 in range(0, n, self.check_chunk):
            t = np.arange(k0, min(k0 + self.check_chunk, n), dtype=float) * step
            if k0 + self.check_chunk >= n:
                t[-1] = duration
            vd, _, _ = self.evaluate(t)
            smin = min(smin, float(np.min(np.abs(np.sin(vd[:, 1])))))
        return smin


class SinusoidYTheta(Trajectory):
    """Paper-style reference for ``v = [y, theta]``::

        y_d(t)     = y0 + a_y sin(w_y t + phi_y)
        theta_d(t) = theta0 + a_th sin(w_th t + phi_th)

    Defaults keep |sin theta_d| >= cos(0.4) = 0.92, far from the singularity.

    Parameters (SI): y0 [m], a_y [m], w_y [rad/s], phi_y [rad], theta0 [rad],
    a_theta [rad], w_theta [rad/s], phi_theta [rad].
    """

    reduction = "y_theta"

    def __init__(self, *, y0: float = 0.0, a_y: float = 1.0, w_y: float = 0.5, phi_y: float = 0.0,
                 theta0: float = math.pi / 2, a_theta: float = 0.4, w_theta: float = 0.5,
                 phi_theta: float = 0.0) -> None:
        self.y0 = _finite("trajectory.y0", y0)
        self.a_y = _finite("trajectory.a_y", a_y)
        self.w_y = _finite("trajectory.w_y", w_y)
        self.phi_y = _finite("trajectory.phi_y", phi_y)
        self.theta0 = _finite("trajectory.theta0", theta0)
        self.a_theta = _finite("trajectory.a_theta", a_theta)
        self.w_theta = _finite("trajectory.w_theta", w_theta)
        self.phi_theta = _finite("trajectory.phi_theta", phi_theta)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        ay, wy, py = self.a_y, self.w_y, self.phi_y
        at, wt, pt = self.a_theta, self.w_theta, self.phi_theta
        sy, cy = np.sin(wy * t + py), np.cos(wy * t + py)
        st, ct = np.sin(wt * t + pt), np.cos(wt * t + pt)
        vd = np.stack([self.y0 + ay * sy, self.theta0 + at * st], axis=-1)
        vdd = np.stack([ay * wy * cy, at * wt * ct], axis=-1)
        vddd = np.stack([-ay * wy**2 * sy, -at * wt**2 * st], axis=-1)
        return vd, vdd, vddd


class Circle(Trajectory):
    """Circle of radius ``radius`` [m] at angular rate ``omega`` [rad/s] for
    ``v = [s, theta]``: ``s_d = R |w| t``, ``theta_d = theta0 + w t``."""

    reduction = "v_omega"

    def __init__(self, *, radius: float = 1.0, omega: float = 0.5, theta0: float = 0.0) -> None:
        self.radius = _positive("trajectory.radius", radius)
        self.omega = _finite("trajectory.omega", omega)
        if self.omega == 0:
            raise ValueError("trajectory.omega=0.0: must be non-zero")
        self.theta0 = _finite("trajectory.theta0", theta0)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        sp = self.radius * abs(self.omega)
        z = np.zeros_like(t)
        vd = np.stack([sp * t, self.theta0 + self.omega * t], axis=-1)
        vdd = np.stack([sp + z, self.omega + z], axis=-1)
        return vd, vdd, np.stack([z, z], axis=-1)


class FigureEight(Trajectory):
    """Lemniscate of Gerono ``x = a sin(w t)``, ``y = (a/2) sin(2 w t)`` for
    ``v = [s, theta]``.

    ``theta_d = atan2(y', x')`` (continuous), ``s_d = int |p'| dt``; the
    speed and curvature have closed forms, the arc length (an elliptic
    integral) is integrated by composite Gauss-Legendre quadrature.
    """

    reduction = "v_omega"

    def __init__(self, *, a: float = 1.5, omega: float = 0.3) -> None:
        self.a = _positive("trajectory.a", a)
        self.omega = _positive("trajectory.omega", omega)

    def _derivs(self, t):
        a, w = self.a, self.omega
        xd = a * w * np.cos(w * t)
        yd = a * w * np.cos(2 * w * t)
        xdd = -a * w**2 * np.sin(w * t)
        ydd = -2 * a * w**2 * np.sin(2 * w * t)
        xddd = -a * w**3 * np.cos(w * t)
        yddd = -4 * a * w**3 * np.cos(2 * w * t)
        return xd, yd, xdd, ydd, xddd, yddd

    def _speed(self, t):
        xd, yd, *_ = self._derivs(t)
        return np.hypot(xd, yd)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        xd, yd, xdd, ydd, xddd, yddd = self._derivs(t)
        sp2 = xd**2 + yd**2
        sp = np.sqrt(sp2)
        # heading: the continuous branch of atan2 of the velocity.  The velocity
        # direction is (cos wt, cos 2wt): the heading stays in [-5pi/4, pi/4]
        # (pi/4 at t = 0), so the branch cut at pi/2 = -3pi/2 is never crossed
        # and theta_d(t) does not depend on which times are requested.
        theta = np.mod(np.arctan2(yd, xd) + 1.5 * np.pi, 2.0 * np.pi) - 1.5 * np.pi
        cross = xd * ydd - yd * xdd
        thd = cross / sp2
        # d/dt (cross / sp2)
        dcross = xd * yddd - yd * xddd
        dsp2 = 2 * (xd * xdd + yd * ydd)
        thdd = (dcross * sp2 - cross * dsp2) / sp2**2
        spd = (xd * xdd + yd * ydd) / sp
        # arc length: composite 8-point Gauss-Legendre between the sorted
        # requested times and knots every 0.3/omega (round-off accurate on
        # every panel, whatever the spacing of the requested times)
        h_max = 0.3 / self.omega
        t_flat = t.ravel()
        lo_t = min(float(t_flat.min()), 0.0) if t_flat.size else 0.0
        hi_t = max(float(t_flat.max()), 0.0) if t_flat.size else 0.0
        k_lo = math.floor(lo_t / h_max)
        knots = np.arange(k_lo, math.ceil(hi_t / h_max) + 1) * h_max  # includes 0
        allt = np.concatenate([t_flat, knots])
        order = np.argsort(allt, kind="stable")
        ts = allt[order]
        xg, wg = np.polynomial.legendre.leggauss(8)
        mid, half = 0.5 * (ts[1:] + ts[:-1]), 0.5 * (ts[1:] - ts[:-1])
        nodes = mid[:, None] + half[:, None] * xg[None, :]
        cum = np.concatenate([[0.0], np.cumsum((self._speed(nodes) * wg[None, :]).sum(axis=1) * half)])
        i_zero = int(np.flatnonzero(order == t_flat.size - k_lo)[0])  # position of the knot t = 0
        s_all = np.empty_like(allt)
        s_all[order] = cum - cum[i_zero]
        s_d = s_all[:t_flat.size].reshape(t.shape)
        vd = np.stack([s_d, theta], axis=-1)
        return vd, np.stack([sp, thd], axis=-1), np.stack([spd, thdd], axis=-1)
