"""Plant: the differential-drive nonholonomic mobile robot of eq. (1)-(6).

Generalised coordinates ``q = [x, y, theta]`` locate the midpoint of the
driving-wheel axle (``x, y`` [m]) and the heading (``theta`` [rad]).  The
centre of mass (CoM) sits a distance ``h`` [m] *behind* the axle midpoint, at
``(x - h cos(theta), y - h sin(theta))``; with this convention the printed
inertia matrix of the paper is recovered exactly::

    M(q) = [[m, 0, m1], [0, m, -m2], [m1, -m2, I]],  m1 = m h sin(theta),
                                                     m2 = m h cos(theta)

where ``I`` [kg m^2] is the moment of inertia *about the axle midpoint*
(``I = I_c + m h^2`` with ``I_c`` about the CoM).

Erratum (see docs): the Lagrangian of this ``M`` gives the Coriolis matrix
``V(1,3) = +m2 theta_dot`` (the paper prints ``-m2 theta_dot``).  Only the
Lagrangian-consistent sign makes ``dM_bar/dt - 2 V_bar`` skew-symmetric
(Property 2); :func:`coriolis_printed` keeps the printed matrix for tests.

Two reductions ``q_dot = P(q) nu`` (eq. 4) are offered, with ``nu = v_dot``
the reduced velocity:

``y_theta`` (the paper's choice, v = [y, theta])
    ``P = [[cot th, 0], [1, 0], [0, 1]]``; ``M_bar = diag(m / sin^2 th, I)``;
    singular where ``sin(theta) = 0``; ``x`` is not controlled.
``v_omega`` (v = [s, theta], s the travelled arc length)
    ``P = [[cos th, 0], [sin th, 0], [0, 1]]``; ``M_bar = diag(m, I)``;
    never singular.

Everything here is stateless: parameters come in, derivatives go out.  The
simulation loop owns the state ``z = [x, y, theta, s, nu1, nu2]`` where ``s``
[m] is the signed travelled arc length (``s_dot = u``, the forward speed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

REDUCTIONS = ("y_theta", "v_omega")


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name}={value!r}: must be a finite number > 0")
    return value


def _check_nonneg(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name}={value!r}: must be a finite number >= 0")
    return value


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the plant (SI units).

    Parameters
    ----------
    m : float
        Total mass [kg].
    inertia : float
        Moment of inertia about the axle midpoint, the ``I`` of eq. (1) [kg m^2].
    r : float
        Wheel radius [m].
    b : float
        Half of the distance between the driving wheels [m].
    h : float
        Distance of the CoM behind the axle midpoint [m] (0 removes the
        Coriolis coupling).
    friction_viscous : float
        Viscous friction coefficient at each wheel [N m s/rad].
    friction_coulomb : float
        Coulomb friction torque at each wheel [N m].
    friction_eps : float
        Wheel speed [rad/s] of the tanh smoothing of the Coulomb term.
    """

    m: float = 10.0
    inertia: float = 5.0
    r: float = 0.05
    b: float = 0.5
    h: float = 0.1
    friction_viscous: float = 0.01
    friction_coulomb: float = 0.05
    friction_eps: float = 0.1

    def __post_init__(self) -> None:
        for name in ("m", "inertia", "r", "b", "friction_eps"):
            _check_positive(f"robot.{name}", getattr(self, name))
        for name in ("h", "friction_viscous", "friction_coulomb"):
            _check_nonneg(f"robot.{name}", getattr(self, name))


@dataclass(frozen=True)
class ParameterChange:
    """A step change of the plant's mass properties at ``time`` [s].

    ``None`` keeps the previous value.  Used to model a payload picked up
    during the run; the controllers never see these values.
    """

    time: float
    m: float | None = None
    inertia: float | None = None
    h: float | None = None


@dataclass(frozen=True)
class Robot:
    """The plant: nominal parameters, reduction and an optional schedule of
    parameter changes (uncertainty).

    Parameters
    ----------
    params : RobotParams
        Parameters at ``t = 0``.
    reduction : {"y_theta", "v_omega"}
        Choice of reduced coordinates (see module docstring).
    changes : sequence of ParameterChange
        Step changes of m, I, h during the run, sorted by time.
    nominal : RobotParams, optional
        The parameters a model-based controller may know: the configured
        robot *without* the plant/nominal mismatch factors and without the
        payload changes (see :func:`make_robot`).  ``None`` means ``params``.
    tau_limit : float, optional
        Wheel torque saturation [N m] (> 0): each applied wheel torque is clipped to
        ``[-tau_limit, tau_limit]`` (:mod:`nhmr_exp.model.hardware`); ``None``: no limit.
    """

    params: RobotParams = field(default_factory=RobotParams)
    reduction: str = "y_theta"
    changes: tuple[ParameterChange, ...] = ()
    nominal: RobotParams | None = None
    tau_limit: float | None = None

    def __post_init__(self) -> None:
        if self.tau_limit is not None:
            lim = self.tau_limit
            if not (isinstance(lim, (int, float)) and not isinstance(lim, bool) and math.isfinite(lim) and lim > 0):
                raise ValueError(f"robot.tau_limit={lim!r}: must be > 0 [N m] or null (no saturation)")
        if self.nominal is None:
            object.__setattr__(self, "nominal", self.params)
        if self.reduction not in REDUCTIONS:
            raise ValueError(f"robot.reduction={self.reduction!r}: must be one of {', '.join(REDUCTIONS)}")
        last = -math.inf
        for i, ch in enumerate(self.changes):
            if not (math.isfinite(ch.time) and ch.time >= 0.0):
                raise ValueError(f"robot.changes[{i}].time={ch.time!r}: must be >= 0")
            if ch.time < last:
                raise ValueError(f"robot.changes[{i}].time={ch.time!r}: changes must be sorted by time")
            last = ch.time
            for name in ("m", "inertia"):
                val = getattr(ch, name)
                if val is not None:
                    _check_positive(f"robot.changes[{i}].{name}", val)
            if ch.h is not None:
                _check_nonneg(f"robot.changes[{i}].h", ch.h)

    def schedule(self, t: np.ndarray) -> tuple[list[RobotParams], np.ndarray]:
        """Parameters over a time grid: the distinct parameter sets in force
        (``[params at 0, after change 1, ...]``) and, per time, the index of
        the set in force (vectorised :meth:`params_at`)."""
        t = np.asarray(t, dtype=float)
        sets = [self.params_at(0.0)] + [self.params_at(ch.time) for ch in self.changes]
        times = np.array([ch.time for ch in self.changes], dtype=float)
        idx = np.searchsorted(times - 1e-12, t, side="right") if times.size else np.zeros(t.size, dtype=int)
        return sets, idx

    def params_at(self, t: float) -> RobotParams:
        """Plant parameters in force at time ``t`` [s]."""
        p = self.params
        for ch in self.changes:
            if t + 1e-12 < ch.time:
                break
            p = replace(
                p,
                m=p.m if ch.m is None else ch.m,
                inertia=p.inertia if ch.inertia is None else ch.inertia,
                h=p.h if ch.h is None else ch.h,
            )
        return p


def make_robot(
    *,
    m: float = 10.0,
    inertia: float = 5.0,
    r: float = 0.05,
    b: float = 0.5,
    h: float = 0.1,
    friction_viscous: float = 0.01,
    friction_coulomb: float = 0.05,
    friction_eps: float = 0.1,
    reduction: str = "y_theta",
    changes: Sequence[dict] = (),
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    h_scale: float = 1.0,
    tau_limit: float | None = None,
) -> Robot:
    """Keyword-only factory used by the configs (``_target_``).

    ``mass_scale``, ``inertia_scale`` and ``h_scale`` (> 0, default 1) model a
    plant/nominal *mismatch*: the true ``m``, ``I`` and ``h`` of the plant are
    the configured values times these factors, at ``t = 0`` and in every entry
    of ``changes`` alike (a payload change from 10 to 12 kg becomes 12 to
    14.4 kg at ``mass_scale=1.2``).  The controllers use no model of m, I, h,
    so the factors change only the plant.  ``tau_limit`` [N m] (> 0, or null): wheel torque
    saturation, applied (see :class:`Robot`).
    """
    ms = _check_positive("robot.mass_scale", mass_scale)
    js = _check_positive("robot.inertia_scale", inertia_scale)
    hs = _check_positive("robot.h_scale", h_scale)
    # validate the configured values first, so that an error names the value as written
    m, inertia = _check_positive("robot.m", m), _check_positive("robot.inertia", inertia)
    h = _check_nonneg("robot.h", h)
    params = RobotParams(
        m=m * ms,
        inertia=inertia * js,
        r=r,
        b=b,
        h=h * hs,
        friction_viscous=friction_viscous,
        friction_coulomb=friction_coulomb,
        friction_eps=friction_eps,
    )
    nominal = RobotParams(
        m=m,
        inertia=inertia,
        r=r,
        b=b,
        h=h,
        friction_viscous=friction_viscous,
        friction_coulomb=friction_coulomb,
        friction_eps=friction_eps,
    )
    scales = {"m": ms, "inertia": js, "h": hs}
    chs = []
    for i, c in enumerate(changes):
        c = dict(c)
        unknown = set(c) - {"time", "m", "inertia", "h"}
        if unknown or "time" not in c:
            raise ValueError(f"robot.changes[{i}]={c!r}: needs 'time' and any of 'm', 'inertia', 'h'")
        for key, factor in scales.items():
            if c.get(key) is not None:
                c[key] = float(c[key]) * factor
        chs.append(ParameterChange(**c))
    return Robot(params=params, reduction=reduction, changes=tuple(chs), nominal=nominal, tau_limit=tau_limit)


# ---------------------------------------------------------------------------
# Full 3-DOF matrices, eq. (1)
# ---------------------------------------------------------------------------


def inertia_matrix(q: np.ndarray, p: RobotParams) -> np.ndarray:
    """M(q) of eq. (1), shape (3, 3) [kg, kg m, kg m^2]."""
    th = q[2]
    m1 = p.m * p.h * math.sin(th)
    m2 = p.m * p.h * math.cos(th)
    return np.array([[p.m, 0.0, m1], [0.0, p.m, -m2], [m1, -m2, p.inertia]])


def coriolis_matrix(q: np.ndarray, qd: np.ndarray, p: RobotParams) -> np.ndarray:
    """Lagrangian-consistent V(q, q_dot), shape (3, 3).

    ``V(1,3) = +m2 theta_dot`` and ``V(2,3) = +m1 theta_dot`` (the paper
    prints ``-m2 theta_dot`` for the first entry).
    """
    th, thd = q[2], qd[2]
    m1 = p.m * p.h * math.sin(th)
    m2 = p.m * p.h * math.cos(th)
    return np.array([[0.0, 0.0, m2 * thd], [0.0, 0.0, m1 * thd], [0.0, 0.0, 0.0]])


def coriolis_printed(q: np.ndarray, qd: np.ndarray, p: RobotParams) -> np.ndarray:
    """V(q, q_dot) exactly as printed in the paper (wrong sign of V(1,3)); tests only."""
    V = coriolis_matrix(q, qd, p)
    V[0, 2] = -V[0, 2]
    return V


def input_matrix(q: np.ndarray, p: RobotParams) -> np.ndarray:
    """B(q) of eq. (1), shape (3, 2); columns: right and left wheel torque."""
    c, s = math.cos(q[2]), math.sin(q[2])
    return np.array([[c, c], [s, s], [p.b, -p.b]]) / p.r


def constraint_matrix(q: np.ndarray) -> np.ndarray:
    """A(q) of eq. (2), shape (1, 3): ``A q_dot = -x_dot sin th + y_dot cos th``."""
    return np.array([[-math.sin(q[2]), math.cos(q[2]), 0.0]])


def reduction_matrix(q: np.ndarray, reduction: str) -> np.ndarray:
    """P(q) with ``q_dot = P nu`` (eq. 4) and ``P^T A^T = 0`` (eq. 3), shape (3, 2)."""
    th = q[2]
    if reduction == "y_theta":
        return np.array([[math.cos(th) / math.sin(th), 0.0], [1.0, 0.0], [0.0, 1.0]])
    return np.array([[math.cos(th), 0.0], [math.sin(th), 0.0], [0.0, 1.0]])


def reduction_matrix_dot(q: np.ndarray, qd: np.ndarray, reduction: str) -> np.ndarray:
    """dP/dt along the motion, shape (3, 2)."""
    th, thd = q[2], qd[2]
    if reduction == "y_theta":
        return np.array([[-thd / math.sin(th) ** 2, 0.0], [0.0, 0.0], [0.0, 0.0]])
    return np.array([[-math.sin(th) * thd, 0.0], [math.cos(th) * thd, 0.0], [0.0, 0.0]])


def wheel_speeds(q: np.ndarray, qd: np.ndarray, p: RobotParams) -> tuple[float, float]:
    """Angular speeds of the right and left wheels [rad/s] for a motion that
    satisfies the constraint."""
    u = qd[0] * math.cos(q[2]) + qd[1] * math.sin(q[2])
    return (u + p.b * qd[2]) / p.r, (u - p.b * qd[2]) / p.r


def wheel_friction(q: np.ndarray, qd: np.ndarray, p: RobotParams) -> np.ndarray:
    """Friction torque at each wheel [N m]: viscous + tanh-smoothed Coulomb.

    Bounded by ``f_c + f_v |wheel speed|``, hence ``F_bar`` satisfies
    Assumption 1.
    """
    wr, wl = wheel_speeds(q, qd, p)
    fv, fc, eps = p.friction_viscous, p.friction_coulomb, p.friction_eps
    return np.array([fv * wr + fc * math.tanh(wr / eps), fv * wl + fc * math.tanh(wl / eps)])


def friction_vector(q: np.ndarray, qd: np.ndarray, p: RobotParams) -> np.ndarray:
    """F(q_dot) of eq. (1) [N, N, N m]: the wheel friction mapped by B(q)."""
    return input_matrix(q, p) @ wheel_friction(q, qd, p)


# ---------------------------------------------------------------------------
# Reduced model, eq. (6): M_bar nu_dot + V_bar nu + F_bar + tau_bar_d = P^T B tau
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Reduced:
    """Terms of the reduced model (6) at one state (from the full matrices)."""

    M_bar: np.ndarray  # (2, 2)
    V_bar: np.ndarray  # (2, 2)
    F_bar: np.ndarray  # (2,)
    tau_d_bar: np.ndarray  # (2,)
    PtB: np.ndarray  # (2, 2)


def qdot_from_nu(q: np.ndarray, nu: np.ndarray, reduction: str) -> np.ndarray:
    """q_dot = P(q) nu (eq. 4)."""
    return reduction_matrix(q, reduction) @ nu


def reduced_terms(
    q: np.ndarray, nu: np.ndarray, p: RobotParams, reduction: str, T_d: np.ndarray | None = None
) -> Reduced:
    """M_bar, V_bar, F_bar, tau_bar_d and P^T B of eq. (6), computed from the
    full 3-DOF matrices (reference implementation)."""
    P = reduction_matrix(q, reduction)
    qd = P @ nu
    Pd = reduction_matrix_dot(q, qd, reduction)
    M = inertia_matrix(q, p)
    V = coriolis_matrix(q, qd, p)
    M_bar = P.T @ M @ P
    V_bar = P.T @ M @ Pd + P.T @ V @ P
    F_bar = P.T @ friction_vector(q, qd, p)
    td = np.zeros(3) if T_d is None else np.asarray(T_d, dtype=float)
    return Reduced(M_bar, V_bar, F_bar, P.T @ td, P.T @ input_matrix(q, p))


def reduced_closed_form(q: np.ndarray, nu: np.ndarray, p: RobotParams, reduction: str):
    """Closed forms of M_bar and V_bar (derived by hand; tests check them
    against :func:`reduced_terms`).

    y_theta: ``M_bar = diag(m/s^2, I)``,
    ``V_bar = [[-m c thd / s^3, m h thd / s], [-m h thd / s, 0]]``.
    v_omega: ``M_bar = diag(m, I)``, ``V_bar = [[0, m h thd], [-m h thd, 0]]``.
    """
    th, thd = q[2], nu[1]
    s, c = math.sin(th), math.cos(th)
    if reduction == "y_theta":
        M_bar = np.diag([p.m / s**2, p.inertia])
        V_bar = np.array([[-p.m * c * thd / s**3, p.m * p.h * thd / s], [-p.m * p.h * thd / s, 0.0]])
    else:
        M_bar = np.diag([p.m, p.inertia])
        V_bar = np.array([[0.0, p.m * p.h * thd], [-p.m * p.h * thd, 0.0]])
    return M_bar, V_bar


def input_gain(theta: float, p: RobotParams, reduction: str) -> np.ndarray:
    """P^T B (2, 2), mapping wheel torques to the reduced generalised force.

    y_theta: ``(1/r) [[1/s, 1/s], [b, -b]]``; v_omega: ``(1/r) [[1, 1], [b, -b]]``.
    """
    g = 1.0 / math.sin(theta) if reduction == "y_theta" else 1.0
    return np.array([[g, g], [p.b, -p.b]]) / p.r


def wheel_torques(tau_bar: np.ndarray, theta: float, p: RobotParams, reduction: str) -> np.ndarray:
    """tau = (P^T B)^{-1} tau_bar (eq. 17), closed form; returns [right, left] [N m]."""
    return np.array(wheel_torques_scalar(tau_bar[0], tau_bar[1], theta, p.r, p.b, reduction == "y_theta"))


def wheel_torques_scalar(tb1, tb2, theta, r, b, ytheta):
    """:func:`wheel_torques` on plain floats: ``(tau_right, tau_left)`` [N m].

    ``tau = (P^T B)^{-1} tau_bar`` with ``P^T B = (1/r) [[g, g], [b, -b]]``,
    ``g = 1/sin(theta)`` (y_theta) or 1 (v_omega).  Compiled by
    :mod:`nhmr_exp.model.fast` for the kernel; the reference loop calls it too.
    """
    if ytheta:
        g = math.sin(theta)
    else:
        g = 1.0
    a = 0.5 * r * g * tb1
    d = 0.5 * r * tb2 / b
    return a + d, a - d


def nominal_terms(th, n1, n2, m, I, h, r, b, fv, fc, eps, ytheta):
    """Closed-form terms of the reduced model (6) at one state, on plain floats.

    Returns ``(M11, M22, Vn1, Vn2, F1, F2)``: ``M_bar = diag(M11, M22)``, the
    Coriolis term ``V_bar nu`` and the friction ``F_bar = P^T B tau_f``
    (the same arithmetic as :func:`rhs_scalar`; tests check them against
    :func:`reduced_terms`).  Used by the computed-torque baseline with the
    nominal parameters.  Units: [kg or kg/rad^2..., SI]; ``th`` [rad],
    ``n1, n2`` the reduced velocity.
    """
    s = math.sin(th)
    c = math.cos(th)
    if ytheta:
        u = n1 / s
    else:
        u = n1
    wr = (u + b * n2) / r
    wl = (u - b * n2) / r
    fr = fv * wr + fc * math.tanh(wr / eps)
    fl = fv * wl + fc * math.tanh(wl / eps)
    if ytheta:
        return (
            m / (s * s),
            I,
            -m * c * n2 / s**3 * n1 + m * h * n2 / s * n2,
            -m * h * n2 / s * n1,
            (fr + fl) / (r * s),
            b * (fr - fl) / r,
        )
    return m, I, m * h * n2 * n2, -m * h * n2 * n1, (fr + fl) / r, b * (fr - fl) / r


def rhs(t: float, z: np.ndarray, tau: np.ndarray, p: RobotParams, reduction: str, T_d: np.ndarray) -> np.ndarray:
    """Stateless plant right-hand side ``dz/dt`` for ``z = [x, y, th, s, nu1, nu2]``.

    Implements eq. (4) for the kinematics and eq. (6) solved for ``nu_dot``
    (``A^T lambda`` drops out since ``P^T A^T = 0``), in closed form (fast path
    of :func:`reduced_terms`; tests check they agree).

    Parameters
    ----------
    t : float
        Time [s] (unused: the model is autonomous; kept for the
        ``rhs(t, x, u, params)`` convention).
    z : ndarray, shape (6,)
    tau : ndarray, shape (2,)
        Wheel torques [right, left] [N m].
    p : RobotParams
    reduction : {"y_theta", "v_omega"}
    T_d : ndarray, shape (3,)
        External disturbance of eq. (1) [N, N, N m].
    """
    return np.array(
        rhs_scalar(
            z[2],
            z[4],
            z[5],
            tau[0],
            tau[1],
            p.m,
            p.inertia,
            p.h,
            p.r,
            p.b,
            p.friction_viscous,
            p.friction_coulomb,
            p.friction_eps,
            T_d[0],
            T_d[1],
            T_d[2],
            reduction == "y_theta",
        )
    )


def rhs_scalar(th, n1, n2, tau_r, tau_l, m, I, h, r, b, fv, fc, eps, fx, fy, ft, ytheta):
    """The arithmetic of :func:`rhs` on plain floats; returns the 6 derivatives.

    Shared by the reference loop and the compiled loop (:mod:`nhmr_exp.model.fast`
    compiles this very function with numba), so the plant is written once.
    """
    s = math.sin(th)
    c = math.cos(th)
    if ytheta:
        xd = n1 * c / s
        yd = n1
        u = n1 / s
    else:
        xd = n1 * c
        yd = n1 * s
        u = n1
    # wheel friction torques
    wr = (u + b * n2) / r
    wl = (u - b * n2) / r
    fr = fv * wr + fc * math.tanh(wr / eps)
    fl = fv * wl + fc * math.tanh(wl / eps)
    if ytheta:
        # P^T B (tau - tau_f) - V_bar nu - P^T T_d ; M_bar = diag(m/s^2, I)
        g1 = (tau_r + tau_l - fr - fl) / (r * s) - (-m * c * n2 / s**3 * n1 + m * h * n2 / s * n2) - (c / s * fx + fy)
        g2 = b * (tau_r - tau_l - fr + fl) / r - (-m * h * n2 / s * n1) - ft
        d1 = g1 * s * s / m
    else:
        g1 = (tau_r + tau_l - fr - fl) / r - m * h * n2 * n2 - (c * fx + s * fy)
        g2 = b * (tau_r - tau_l - fr + fl) / r + m * h * n2 * n1 - ft
        d1 = g1 / m
    return xd, yd, n2, u, d1, g2 / I


def rhs_reference(
    t: float, z: np.ndarray, tau: np.ndarray, p: RobotParams, reduction: str, T_d: np.ndarray
) -> np.ndarray:
    """Same as :func:`rhs`, computed from the full matrices (slow, for tests)."""
    q, nu = z[:3], z[4:]
    red = reduced_terms(q, nu, p, reduction, T_d)
    nud = np.linalg.solve(red.M_bar, red.PtB @ tau - red.V_bar @ nu - red.F_bar - red.tau_d_bar)
    qd = qdot_from_nu(q, nu, reduction)
    u = qd[0] * math.cos(q[2]) + qd[1] * math.sin(q[2])
    return np.concatenate([qd, [u], nud])
