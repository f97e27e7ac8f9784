"""The control laws, written once as compiled scalar functions.

:func:`law_step` computes one control instant of every built-in controller
from plain floats and a :class:`Law` record (the controller's parameters and
its adaptive state in small arrays, updated in place).  The compiled closed
loop (:mod:`nhmr_exp.model.fast`) calls it from inside its kernel; the
controller classes' ``step()`` (the reference loop) call the very same
compiled function, so the reference is a caller, not a copy -- as
:func:`nhmr_exp.model.robot.rhs_scalar` is for the plant.

Laws (``Law.kind``):

``NEURAL`` -- RBF-network sliding mode control (the paper's eq. 7, 11-12, 15-17, 19, 20)::

    S       = D^{alpha+1} eta + eta_dot + lam eta          (7)   (fractional surface, ``paper``)
            = eta_dot + lam eta + lam2 D^{alpha-1} eta           (fractional-integral surface, ``integral``)
            = eta_dot + lam eta                                  (integer surface)
    tau_bar = W_hat^T xi(y) + K1 S + K2 sw(S) + chi        (17)
    mu_hat  = H^T phi_hat,  H = [1, ||nu||, 1, 1]          (15)
    chi     = mu_hat^2 S / (mu_hat ||S|| + delta)          (16)
    W_hat  += dt gamma_w xi S^T                            (19)
    phi_hat+= dt Lambda_phi H ||S||                        (20)

  with a network of zero nodes it is the plain sliding mode law
  ``K1 S + K2 sw(S)`` (the ``smc`` baseline).  ``Law.adaptation`` replaces
  (19), (20) and (16) by a bounded variant (docs/controllers.md), forward Euler
  at the control period ``h``; every variant bounds W_hat, phi_hat and hence
  mu_hat and |chi| <= mu_hat:

  * ``PAPER``: (16), (19), (20) as printed (unbounded);
  * ``EMOD``: e-modification (Narendra & Annaswamy 1987; Lewis, Yesildirek &
    Liu 1996; Fierro & Lewis 1998)::

        W_hat  += h gamma_w (xi S^T - kappa_w ||S|| W_hat)
        phi_hat+= h Lambda_phi (H ||S|| - kappa_phi ||S|| phi_hat)

  * ``SIGMA``: sigma-modification (Ioannou & Kokotovic 1983; Ioannou & Sun
    1996, Sec. 8.5.2) on both: ``- sigma_w W_hat``, ``- sigma_phi phi_hat``;
  * ``PROJECTION``: the smooth projection operator of Lavretsky & Wise (2013,
    Sec. 11.4) onto ``||W_hat||_F <= W_max`` and ``0 <= phi_hat <= phi_max``
    (tolerance :data:`PROJ_TOL`), then a hard clip onto the same set, so that no
    Euler step leaves it;
  * ``DEADZONE``: boundary layer ``chi = mu_hat S / max(||S||, eps)``
    (Slotine & Li 1991, Sec. 7.2); W_hat and phi_hat frozen while
    ``||S|| <= eps`` (Ioannou & Sun 1996, Sec. 8.5.4), and clipped to the
    same set as ``PROJECTION`` after each step outside it, so that the gain
    ``mu_hat / eps`` of chi is bounded even when ||S|| leaves the dead zone often.

``CTC_PD`` -- computed torque with the nominal model plus PD on eta (a baseline, ours)::

    tau_bar = M_bar(q) (v_d_ddot + Kd eta_dot + Kp eta) + V_bar(q, nu) nu + F_bar(nu)   (model of eq. 6)

``Law.aw_lim`` > 0 (anti-windup ``freeze``): W_hat and phi_hat are frozen at every control
instant whose command saturates a wheel, ``max |tau_i| > tau_limit`` with ``tau = (P^T B)^{-1}
tau_bar`` -- conditional integration (Astrom & Hagglund, *Advanced PID Control*, ISA 2006,
Sec. 3.5: the integrator is not updated while the actuator saturates), applied to the adaptive
states, which are the integrators of this law.

The fractional operators (``Law.fractional`` 1: orders alpha+1, alpha+2 of eq. 7; 2: orders
alpha-1, alpha of the integral surface) are either Grunwald-Letnikov sums or (``definition`` =
``oustaloup``) Oustaloup's band-limited filters of :mod:`nhmr_exp.model.oustaloup` (sections
``ou_sos``, state ``ou_st``).  The GL sums are those of :mod:`nhmr_exp.model.fractional`:
the last ``B`` lags summed here at every step, the far history added by
:class:`~nhmr_exp.model.fractional.FarField` (``acc1, acc2``) between chunks of
``B`` steps (the caller's job: :meth:`NeuralSlidingModeController.far_update`).
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Literal, TypedDict

from nhmr_exp.model.robot import nominal_terms, wheel_torques_scalar

try:  # numba is a dependency, but keep the reference path usable without it
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    # stand-in decorator; mypy keeps checking every call against numba's own stub
    def njit(*args, **kwargs):  # type: ignore[no-redef]  # redefines the import on purpose
        def deco(f):
            return f

        return deco if not (args and callable(args[0])) else args[0]


class JitOptions(TypedDict, total=False):
    """The keyword options of ``njit`` used by the compiled kernels (numba's ``_JITOptions``)."""

    cache: bool
    nogil: bool
    fastmath: bool
    error_model: Literal["python", "numpy"]
    inline: Literal["never", "always"]


#: Law.kind
NEURAL, CTC_PD = 0, 1
#: Law.definition (start-up treatment of the GL sums)
DEFINITION_CODES = {"gl": 0, "caputo": 1, "ramped": 2, "oustaloup": 3}
#: Law.fractional: the sliding surface
INTEGER_SURFACE, PAPER_SURFACE, INTEGRAL_SURFACE = 0, 1, 2
#: Law.switching
SWITCHING_CODES = {"sign": 0, "sat": 1, "tanh": 2}
#: Law.adaptation
PAPER, DEADZONE, PROJECTION, SIGMA, EMOD = range(5)
ADAPTATION_CODES = {"paper": PAPER, "deadzone": DEADZONE, "projection": PROJECTION, "sigma": SIGMA, "emod": EMOD}
#: tolerance eps_p of the smooth projection operator (Lavretsky & Wise 2013, Def. 11.3): the
#: update is bent from ||theta|| = theta_max / sqrt(1 + eps_p) on and is tangent at theta_max
PROJ_TOL = 0.1

#: Every parameter and state array of one controller, as the compiled law reads them.
#: Scalars are floats or ints; arrays are float64 and updated in place (``w_hat``,
#: ``phi``, ``poly``, ``hist`` and the logs ``S .. DEL``, one row per control instant).
Law = namedtuple(
    "Law",
    [
        "kind",
        "fractional",
        "definition",
        "compensator",
        "switching",
        "adaptation",
        "dt",
        "bl",
        "delta0",
        "beta",
        "dz_width",
        "sigma",
        "sigma_w",
        "kappa",
        "kappa_w",
        "w_max",
        "lam",
        "lam2",
        "k1",
        "k2",
        "kp",
        "kd",
        "centres",
        "inv_sigma2",
        "in_scale",
        "gain",
        "w_hat",
        "yv",
        "xi",
        "gamma_phi",
        "phi",
        "phi_max",
        "ramp",
        "poly",
        "hist",
        "wn1",
        "wn2",
        "acc1",
        "acc2",
        "ou_sos",
        "ou_st",
        "aw_lim",
        "aw_geo",
        "scale1",
        "scale2",
        "model",
        "S",
        "F1",
        "F2",
        "CHI",
        "WN",
        "MU",
        "DEL",
    ],
)

_nominal = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(nominal_terms)
_wheel = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(wheel_torques_scalar)


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
def sos_step(sos, st, x):
    """One sample through the cascade of second-order sections ``sos`` ((n, 6), scipy's layout
    ``b0 b1 b2 a0 a1 a2``, ``a0 = 1``) with state ``st`` ((n, 2), updated in place; direct form II
    transposed).  Returns the output.  (The law's own copy is the one
    :mod:`nhmr_exp.model.oustaloup` re-exports.)"""
    for i in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[i, 0], sos[i, 1], sos[i, 2], sos[i, 4], sos[i, 5]
        y = b0 * x + st[i, 0]
        st[i, 0] = b1 * x - a1 * y + st[i, 1]
        st[i, 1] = b2 * x - a2 * y
        x = y
    return x


# inline="always": inlined into the kernel's loop (no per-step call with the whole record)
@njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
def law_step(k, e1, e2, ed1, ed2, nu1, nu2, th, a1, a2, c, yv, xi):
    """One control instant: ``(tau_bar1, tau_bar2) = P^T B tau``; advances the adaptive state.

    Parameters
    ----------
    k : int
        Index of the control instant, ``t_k = k c.dt``.
    e1, e2 : float
        Measured position tracking error eta = v_d - v [m or rad].
    ed1, ed2 : float
        Measured velocity tracking error eta_dot [m/s or rad/s].
    nu1, nu2 : float
        Measured reduced velocity nu = v_dot (H of eq. 15, the model of CTC).
    th : float
        Measured heading [rad] (CTC's model only).
    a1, a2 : float
        Reference acceleration v_d_ddot (CTC only).
    c : Law
        Parameters and state; row ``k`` of the logs is written.
    yv, xi : ndarray
        Scratch arrays of the network input (``c.in_scale.size``) and features
        (``c.centres.shape[0]``): ``c.yv, c.xi``, or the kernel's own (local arrays
        let the compiler keep them out of memory).
    """
    dt = c.dt
    S, F1, F2, CHI = c.S, c.F1, c.F2, c.CHI
    if c.kind == CTC_PD:
        md = c.model
        m11, m22, vn1, vn2, f1, f2 = _nominal(
            th, nu1, nu2, md[0], md[1], md[2], md[3], md[4], md[5], md[6], md[7], md[8] != 0.0
        )
        tb1 = m11 * (a1 + c.kd[0] * ed1 + c.kp[0] * e1) + vn1 + f1
        tb2 = m22 * (a2 + c.kd[1] * ed2 + c.kp[1] * e2) + vn2 + f2
        S[k, 0] = ed1 + c.lam[0] * e1
        S[k, 1] = ed2 + c.lam[1] * e2
        F1[k, 0] = F1[k, 1] = F2[k, 0] = F2[k, 1] = CHI[k, 0] = CHI[k, 1] = 0.0
        c.WN[k] = 0.0
        c.MU[k] = 0.0
        c.DEL[k] = 0.0
        return tb1, tb2
    lam = c.lam
    # ---- sliding surface (7) or the integral surface ------------------------------------
    if c.fractional:
        definition = c.definition
        if definition == 3:  # Oustaloup: band-limited filters from rest, one per operator and channel
            sos, ost = c.ou_sos, c.ou_st
            d11 = sos_step(sos[0], ost[0, 0], e1)
            d12 = sos_step(sos[0], ost[0, 1], e2)
            d21 = sos_step(sos[1], ost[1, 0], e1)
            d22 = sos_step(sos[1], ost[1, 1], e2)
        else:
            hist, poly = c.hist, c.poly
            if k == 0 and definition == 1:  # caputo: Taylor polynomial from the measured start
                poly[0, 0] = e1
                poly[0, 1] = e2
                if c.fractional == 1:  # orders above 1 remove eta_dot(0) t too
                    poly[1, 0] = ed1
                    poly[1, 1] = ed2
            h1 = e1
            h2 = e2
            if definition == 2:  # ramped
                h1 *= c.ramp[k]
                h2 *= c.ramp[k]
            elif definition == 1:
                tk = k * dt
                h1 = h1 - poly[0, 0] - poly[1, 0] * tk
                h2 = h2 - poly[0, 1] - poly[1, 1] * tk
            hist[k, 0] = h1
            hist[k, 1] = h2
            wn1, wn2 = c.wn1, c.wn2
            m_near = min(k + 1, wn1.size)
            a11 = 0.0
            a12 = 0.0
            a21 = 0.0
            a22 = 0.0
            for j in range(m_near):  # near lags of the GL sums; the far ones are in acc1, acc2
                f1 = hist[k - j, 0]
                f2 = hist[k - j, 1]
                a11 += wn1[j] * f1
                a12 += wn1[j] * f2
                a21 += wn2[j] * f1
                a22 += wn2[j] * f2
            d11 = c.scale1 * (a11 + c.acc1[k, 0])
            d12 = c.scale1 * (a12 + c.acc1[k, 1])
            d21 = c.scale2 * (a21 + c.acc2[k, 0])
            d22 = c.scale2 * (a22 + c.acc2[k, 1])
        if c.fractional == 1:  # (7): S = D^{alpha+1} eta + eta_dot + lam eta
            s1 = d11 + ed1 + lam[0] * e1
            s2 = d12 + ed2 + lam[1] * e2
        else:  # integral surface: S = eta_dot + lam eta + lam2 D^{alpha-1} eta
            s1 = ed1 + lam[0] * e1 + c.lam2[0] * d11
            s2 = ed2 + lam[1] * e2 + c.lam2[1] * d12
        yv[0] = e1
        yv[1] = e2
        yv[2] = ed1
        yv[3] = ed2
        yv[4] = d11
        yv[5] = d12
        yv[6] = d21
        yv[7] = d22
    else:
        d11 = 0.0
        d12 = 0.0
        d21 = 0.0
        d22 = 0.0
        s1 = ed1 + lam[0] * e1
        s2 = ed2 + lam[1] * e2
        yv[0] = e1
        yv[1] = e2
        yv[2] = ed1
        yv[3] = ed2
    # ---- RBF network (11)-(12) -----------------------------------------------------
    centres, inv_sigma2, w_hat, in_scale = c.centres, c.inv_sigma2, c.w_hat, c.in_scale
    n_nodes, n_in = centres.shape
    for d in range(n_in):
        yv[d] = yv[d] / in_scale[d]
    o1 = 0.0
    o2 = 0.0
    for i in range(n_nodes):
        acc = 0.0
        for d in range(n_in):
            q = yv[d] - centres[i, d]
            acc += q * q
        xi[i] = math.exp(-acc * inv_sigma2[i])
        o1 += xi[i] * w_hat[i, 0]
        o2 += xi[i] * w_hat[i, 1]
    # ---- switching term and (17) ---------------------------------------------------
    if c.switching == 0:
        sw1 = (s1 > 0) - (s1 < 0) * 1.0
        sw2 = (s2 > 0) - (s2 < 0) * 1.0
    elif c.switching == 1:
        sw1 = min(1.0, max(-1.0, s1 / c.bl))
        sw2 = min(1.0, max(-1.0, s2 / c.bl))
    else:
        sw1 = math.tanh(s1 / c.bl)
        sw2 = math.tanh(s2 / c.bl)
    tb1 = o1 + c.k1[0] * s1 + c.k2[0] * sw1
    tb2 = o2 + c.k1[1] * s2 + c.k2[1] * sw2
    tk = k * dt
    delta = c.delta0 * math.exp(-c.beta * tk)
    ns = math.hypot(s1, s2)
    # ---- adaptive compensator (15), (16), (20) or a bounded variant -------------------
    if c.compensator:
        phi, gp, mode = c.phi, c.gamma_phi, c.adaptation
        nnu = math.hypot(nu1, nu2)
        mu = phi[0] + nnu * phi[1] + phi[2] + phi[3]  # (15)
        if mode == DEADZONE:
            g = mu / max(ns, c.dz_width)  # boundary layer on chi
        else:
            g = mu * mu / (mu * ns + delta)  # (16)
        c1 = g * s1
        c2 = g * s2
        tb1 = tb1 + c1
        tb2 = tb2 + c2
    else:
        nnu = 0.0
        mu = 0.0
        c1 = 0.0
        c2 = 0.0
    # ---- anti-windup: no adaptation at an instant whose command saturates a wheel -------
    frozen = False
    if c.aw_lim > 0.0:
        geo = c.aw_geo
        tr, tl = _wheel(tb1, tb2, th, geo[0], geo[1], geo[2] != 0.0)
        frozen = abs(tr) > c.aw_lim or abs(tl) > c.aw_lim
    if c.compensator and not frozen:
        phi, gp, mode = c.phi, c.gamma_phi, c.adaptation
        if mode == PAPER:  # (20)
            phi[0] += dt * gp[0] * ns
            phi[1] += dt * gp[1] * nnu * ns
            phi[2] += dt * gp[2] * ns
            phi[3] += dt * gp[3] * ns
        elif mode == SIGMA:  # sigma-modification
            sg = c.sigma
            phi[0] += dt * gp[0] * (ns - sg * phi[0])
            phi[1] += dt * gp[1] * (nnu * ns - sg * phi[1])
            phi[2] += dt * gp[2] * (ns - sg * phi[2])
            phi[3] += dt * gp[3] * (ns - sg * phi[3])
        elif mode == EMOD:  # e-modification: leakage kappa ||S|| phi_hat
            kp = c.kappa * ns
            phi[0] += dt * gp[0] * (ns - kp * phi[0])
            phi[1] += dt * gp[1] * (nnu * ns - kp * phi[1])
            phi[2] += dt * gp[2] * (ns - kp * phi[2])
            phi[3] += dt * gp[3] * (ns - kp * phi[3])
        elif mode == PROJECTION:  # smooth projection onto 0 <= phi_i <= phi_max_i, then clip
            for i in range(4):
                hi = 1.0 if i != 1 else nnu
                y = gp[i] * hi * ns  # >= 0: only the upper face can be active
                pm = c.phi_max[i]
                f = ((1.0 + PROJ_TOL) * phi[i] * phi[i] - pm * pm) / (PROJ_TOL * pm * pm)
                if f > 0.0 and y * phi[i] > 0.0:
                    y *= 1.0 - min(f, 1.0)
                phi[i] = min(max(phi[i] + dt * y, 0.0), pm)
        elif ns > c.dz_width:  # DEADZONE: (20) outside the dead zone, then clip
            phi[0] = min(phi[0] + dt * gp[0] * ns, c.phi_max[0])
            phi[1] = min(phi[1] + dt * gp[1] * nnu * ns, c.phi_max[1])
            phi[2] = min(phi[2] + dt * gp[2] * ns, c.phi_max[2])
            phi[3] = min(phi[3] + dt * gp[3] * ns, c.phi_max[3])
    S[k, 0] = s1
    S[k, 1] = s2
    F1[k, 0] = d11
    F1[k, 1] = d12
    F2[k, 0] = d21
    F2[k, 1] = d22
    CHI[k, 0] = c1
    CHI[k, 1] = c2
    wn = 0.0
    for i in range(n_nodes):
        wn += w_hat[i, 0] * w_hat[i, 0] + w_hat[i, 1] * w_hat[i, 1]
    c.WN[k] = math.sqrt(wn)
    c.MU[k] = mu
    c.DEL[k] = delta
    # ---- (19) or its bounded variant ------------------------------------------------
    gw = dt * c.gain
    mode = c.adaptation
    if frozen:
        pass
    elif mode == PAPER:  # (19)
        for i in range(n_nodes):
            w_hat[i, 0] += gw * xi[i] * s1
            w_hat[i, 1] += gw * xi[i] * s2
    elif mode == SIGMA or mode == EMOD:  # leakage sigma_w W_hat or kappa_w ||S|| W_hat
        lk = c.sigma_w if mode == SIGMA else c.kappa_w * ns
        for i in range(n_nodes):
            w_hat[i, 0] += gw * (xi[i] * s1 - lk * w_hat[i, 0])
            w_hat[i, 1] += gw * (xi[i] * s2 - lk * w_hat[i, 1])
    elif n_nodes > 0 and (mode == PROJECTION or ns > c.dz_width):  # projection; dead zone
        r = 0.0
        wm2 = c.w_max * c.w_max
        if mode == PROJECTION:
            # smooth projection of y = xi S^T onto ||W_hat||_F <= W_max; <W_hat, y> = S^T W_hat^T xi
            f = ((1.0 + PROJ_TOL) * wn - wm2) / (PROJ_TOL * wm2)
            wy = s1 * o1 + s2 * o2
            if f > 0.0 and wy > 0.0:
                r = min(f, 1.0) * wy / wn
        wn = 0.0
        for i in range(n_nodes):
            w_hat[i, 0] += gw * (xi[i] * s1 - r * w_hat[i, 0])
            w_hat[i, 1] += gw * (xi[i] * s2 - r * w_hat[i, 1])
            wn += w_hat[i, 0] * w_hat[i, 0] + w_hat[i, 1] * w_hat[i, 1]
        if wn > wm2:  # hard clip: no Euler step leaves the ball
            q = c.w_max / math.sqrt(wn)
            for i in range(n_nodes):
                w_hat[i, 0] *= q
                w_hat[i, 1] *= q
    return tb1, tb2
