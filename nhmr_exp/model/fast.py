"""Compiled closed loop for the RBF sliding mode controllers (numba).

The reference loop (:func:`nhmr_exp.model.simulate.simulate` with
``engine="reference"``) is plain Python around small NumPy arrays: clear,
but it spends most of its time on call overhead.  This module runs the same
sampled-data loop -- measurement, control law (7), (15)-(17), (19), (20),
wheel-torque conversion, RK4 plant step, divergence checks -- as one
compiled kernel with scalar arithmetic, for the controllers derived from
:class:`~nhmr_exp.model.controllers.base.NeuralSlidingModeController` whose
``surface`` is one of the two built-in ones.  The fractional sums keep the
full history exactly: the last ``block`` (256) lags are summed in the kernel and
the far history by blocked FFT (:class:`~nhmr_exp.model.fractional.FarField`)
between chunks of ``block`` steps.

Results equal the reference loop to round-off (tested); any other
controller falls back to the reference loop (``engine="auto"``).

The kernel is compiled on first use and cached on disk by numba
(``cache=True``, in ``__pycache__``); the first run in a fresh install pays
the compile time (a few seconds, see docs/performance.md).
"""

from __future__ import annotations

import math

import numpy as np

from nhmr_exp.model.robot import rhs_scalar

try:  # numba is a dependency, but keep the reference path usable without it
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        def deco(f):
            return f
        return deco if not (args and callable(args[0])) else args[0]


# status codes returned by the kernel
OK, DONE, NONFINITE_TAU, TAU_MAX, NONFINITE_STATE, STATE_MAX, SINGULAR = range(7)


#: the plant of nhmr_exp.model.robot, compiled (one source for both loops); numpy's error model
#: turns a division by zero into inf/nan, which the kernel reports as a non-finite state
_rhs6 = njit(cache=True, fastmath=False, error_model="numpy")(rhs_scalar)


@njit(cache=True, fastmath=False, error_model="numpy")
def _rhs(z, tau_r, tau_l, m, I, h, r, b, fv, fc, eps, fx, fy, ft, ytheta, out):
    d = _rhs6(z[2], z[4], z[5], tau_r, tau_l, m, I, h, r, b, fv, fc, eps, fx, fy, ft, ytheta)
    for i in range(6):
        out[i] = d[i]


@njit(cache=True, fastmath=False, error_model="numpy")
def _kernel(k0, k1, n_last, z, dt, h_sub, substeps,
            vd, vdd, td, noise, pm, pI, ph, geo, ytheta,
            fractional, compensator, switching, bl, lam, k1g, k2g,
            centres, inv_sigma2, in_scale, gain, w_hat,
            gamma_phi, phi, delta0, beta,
            definition, ramp, poly, hist, wn1, wn2, acc1, acc2, scale1, scale2,
            tau_max, sin_min, state_max,
            S, F1, F2, CHI, WN, MU, DEL, ST, ETA, V, TAUB, TAU, bad):
    r, b, fv, fc, eps = geo[0], geo[1], geo[2], geo[3], geo[4]
    n_nodes, n_in = centres.shape
    B = wn1.size
    yv = np.empty(n_in)
    xi = np.empty(n_nodes)
    k1v = np.empty(6)
    k2v = np.empty(6)
    k3v = np.empty(6)
    k4v = np.empty(6)
    zt = np.empty(6)
    for k in range(k0, k1):
        x, y, th, arc, n1, n2 = z[0], z[1], z[2], z[3], z[4], z[5]
        ST[k, 0] = x
        ST[k, 1] = y
        ST[k, 2] = th
        ST[k, 3] = arc
        ST[k, 4] = n1
        ST[k, 5] = n2
        if ytheta:
            v1 = y
        else:
            v1 = arc
        v2 = th
        V[k, 0] = v1
        V[k, 1] = v2
        mv1 = v1 + noise[k, 0]
        mv2 = v2 + noise[k, 1]
        nu1 = n1 + noise[k, 2]
        nu2 = n2 + noise[k, 3]
        e1 = vd[k, 0] - mv1
        e2 = vd[k, 1] - mv2
        ed1 = vdd[k, 0] - nu1
        ed2 = vdd[k, 1] - nu2
        # the recorded (true) tracking error; the controller sees the measured one
        ETA[k, 0] = vd[k, 0] - v1
        ETA[k, 1] = vd[k, 1] - v2
        ETA[k, 2] = vdd[k, 0] - n1
        ETA[k, 3] = vdd[k, 1] - n2
        # ---- sliding surface ------------------------------------------------
        if fractional:
            if k == 0 and definition == 1:  # caputo: Taylor polynomial from the measured start
                poly[0, 0] = e1
                poly[0, 1] = e2
                poly[1, 0] = ed1
                poly[1, 1] = ed2
            h1 = e1
            h2 = e2
            if definition == 2:  # ramped
                h1 *= ramp[k]
                h2 *= ramp[k]
            elif definition == 1:
                tk = k * dt
                h1 = h1 - poly[0, 0] - poly[1, 0] * tk
                h2 = h2 - poly[0, 1] - poly[1, 1] * tk
            hist[k, 0] = h1
            hist[k, 1] = h2
            m_near = min(k + 1, B)
            a11 = 0.0
            a12 = 0.0
            a21 = 0.0
            a22 = 0.0
            for j in range(m_near):
                f1 = hist[k - j, 0]
                f2 = hist[k - j, 1]
                a11 += wn1[j] * f1
                a12 += wn1[j] * f2
                a21 += wn2[j] * f1
                a22 += wn2[j] * f2
            d11 = scale1 * (a11 + acc1[k, 0])
            d12 = scale1 * (a12 + acc1[k, 1])
            d21 = scale2 * (a21 + acc2[k, 0])
            d22 = scale2 * (a22 + acc2[k, 1])
            s1 = d11 + ed1 + lam[0] * e1
            s2 = d12 + ed2 + lam[1] * e2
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
        # ---- RBF network (11)-(12) -----------------------------------------------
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
        # ---- switching term ----------------------------------------------------
        if switching == 0:
            sw1 = (s1 > 0) - (s1 < 0) * 1.0
            sw2 = (s2 > 0) - (s2 < 0) * 1.0
        elif switching == 1:
            sw1 = min(1.0, max(-1.0, s1 / bl))
            sw2 = min(1.0, max(-1.0, s2 / bl))
        else:
            sw1 = math.tanh(s1 / bl)
            sw2 = math.tanh(s2 / bl)
        tb1 = o1 + k1g[0] * s1 + k2g[0] * sw1
        tb2 = o2 + k1g[1] * s2 + k2g[1] * sw2
        tk = k * dt
        delta = delta0 * math.exp(-beta * tk)
        ns = math.hypot(s1, s2)
        if compensator:
            nnu = math.hypot(nu1, nu2)
            mu = phi[0] + nnu * phi[1] + phi[2] + phi[3]
            g = mu * mu / (mu * ns + delta)
            c1 = g * s1
            c2 = g * s2
            tb1 = tb1 + c1
            tb2 = tb2 + c2
            phi[0] += dt * gamma_phi[0] * ns
            phi[1] += dt * gamma_phi[1] * nnu * ns
            phi[2] += dt * gamma_phi[2] * ns
            phi[3] += dt * gamma_phi[3] * ns
        else:
            mu = 0.0
            c1 = 0.0
            c2 = 0.0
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
        WN[k] = math.sqrt(wn)
        MU[k] = mu
        DEL[k] = delta
        gw = dt * gain
        for i in range(n_nodes):                       # (19)
            w_hat[i, 0] += gw * xi[i] * s1
            w_hat[i, 1] += gw * xi[i] * s2
        # ---- wheel torques tau = (P^T B)^-1 tau_bar -----------------------------------
        if ytheta:
            gg = math.sin(mv2)
        else:
            gg = 1.0
        aa = 0.5 * r * gg * tb1
        dd = 0.5 * r * tb2 / b
        tr = aa + dd
        tl = aa - dd
        TAUB[k, 0] = tb1
        TAUB[k, 1] = tb2
        TAU[k, 0] = tr
        TAU[k, 1] = tl
        if not (math.isfinite(tr) and math.isfinite(tl)):
            return k, NONFINITE_TAU
        if max(abs(tr), abs(tl)) > tau_max:
            bad[0] = max(abs(tr), abs(tl))
            return k + 1, TAU_MAX
        if k == n_last:
            return k + 1, DONE
        # ---- plant: RK4 over the hold interval ------------------------------------------
        m, I, hh = pm[k], pI[k], ph[k]
        fx, fy, ft = td[k, 0], td[k, 1], td[k, 2]
        for _ in range(substeps):
            _rhs(z, tr, tl, m, I, hh, r, b, fv, fc, eps, fx, fy, ft, ytheta, k1v)
            for i in range(6):
                zt[i] = z[i] + 0.5 * h_sub * k1v[i]
            _rhs(zt, tr, tl, m, I, hh, r, b, fv, fc, eps, fx, fy, ft, ytheta, k2v)
            for i in range(6):
                zt[i] = z[i] + 0.5 * h_sub * k2v[i]
            _rhs(zt, tr, tl, m, I, hh, r, b, fv, fc, eps, fx, fy, ft, ytheta, k3v)
            for i in range(6):
                zt[i] = z[i] + h_sub * k3v[i]
            _rhs(zt, tr, tl, m, I, hh, r, b, fv, fc, eps, fx, fy, ft, ytheta, k4v)
            for i in range(6):
                zt[i] = z[i] + (h_sub / 6.0) * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i])
            for i in range(6):
                z[i] = zt[i]
        zmax = 0.0
        for i in range(6):
            if not math.isfinite(z[i]):
                return k + 1, NONFINITE_STATE
            zmax = max(zmax, abs(z[i]))
        if zmax > state_max:
            return k + 1, STATE_MAX
        if ytheta and abs(math.sin(z[2])) < sin_min:
            bad[0] = abs(math.sin(z[2]))
            return k + 1, SINGULAR
    return k1, OK


def supports(controller) -> bool:
    """True if the compiled loop implements this controller exactly.

    Only the verified built-in classes qualify (a subclass may override any
    method the kernel replaces); everything else runs on the reference loop.
    """
    from nhmr_exp.model.controllers import FOSMCRBF, SMCRBF, FOSMCRBFNoChi
    from nhmr_exp.model.neural import RBFNetwork

    return (HAVE_NUMBA and type(controller) in (FOSMCRBF, FOSMCRBFNoChi, SMCRBF)
            and type(controller.rbf) is RBFNetwork)


def run(*, robot, controller, t, vd, vdd, vddd, td, noise, z0, sim, on_block, block_steps, should_stop,
        block: int = 256):
    """Run the compiled loop; returns ``(sig, status, reason, k_done, k_block)``: the signals, the
    status and reason of the reference loop, the number of valid samples and the end of the
    last block already handed to ``on_block``.

    ``sig`` is the dict of signal arrays of :data:`nhmr_exp.model.simulate.SIGNALS`
    (full length; the caller truncates to ``k_done``).
    """
    from nhmr_exp.model.controllers.base import FractionalSurfaceMixin
    from nhmr_exp.model.fractional import FarField, gl_weights, smooth_ramp
    from nhmr_exp.model.simulate import allocate_signals

    n_rec = t.size
    n = n_rec - 1
    dt = sim.dt
    ctl = controller
    ctl.reset(dt=dt, n_steps=n_rec)
    fractional = isinstance(ctl, FractionalSurfaceMixin)
    sets, idx = robot.schedule(t)
    p0 = sets[0]
    pm = np.array([p.m for p in sets])[idx]
    pI = np.array([p.inertia for p in sets])[idx]
    ph = np.array([p.h for p in sets])[idx]
    geo = np.array([p0.r, p0.b, p0.friction_viscous, p0.friction_coulomb, p0.friction_eps])
    ytheta = robot.reduction == "y_theta"
    # fractional operators: weights, near/far split
    if fractional:
        if ctl.memory_s is not None and ctl.memory_s < dt:
            raise ValueError(f"controller.memory_s={ctl.memory_s!r}: shorter than one control period dt={dt}")
        window = n_rec if ctl.memory_s is None else min(int(round(ctl.memory_s / dt)) + 1, n_rec)
        w1 = gl_weights(ctl.alpha + 1.0, window)
        w2 = gl_weights(ctl.alpha + 2.0, window)
        far = FarField(np.stack([w1, w2]), n_max=n_rec, width=2, block=block)
        B = min(block, window)
        wn1, wn2 = w1[:B].copy(), w2[:B].copy()
        acc1, acc2 = far.acc[0], far.acc[1]
        scale1, scale2 = dt ** (-(ctl.alpha + 1.0)), dt ** (-(ctl.alpha + 2.0))
        definition = {"gl": 0, "caputo": 1, "ramped": 2}[ctl.definition]
        ramp = smooth_ramp(t, ctl.ramp_s) if definition == 2 else np.ones(1)
    else:
        far = None
        wn1 = wn2 = np.zeros(1)
        acc1 = acc2 = np.zeros((1, 2))
        scale1 = scale2 = 0.0
        definition = 0
        ramp = np.ones(1)
    hist = np.zeros((n_rec if fractional else 1, 2))
    poly = np.zeros((2, 2))
    rbf = ctl.rbf
    w_hat = rbf.w_hat  # updated in place
    phi = ctl.phi_hat  # updated in place
    log = ctl.log
    bad = np.zeros(1)
    z = np.array(z0, dtype=float)
    switching = {"sign": 0, "sat": 1, "tanh": 2}[ctl.switching]
    sig = allocate_signals(ctl, t, vd, vdd, vddd, td)

    def rows(*names):
        """The kernel's (n, k) output array whose columns *are* the result signals (no copy)."""
        block = np.zeros((len(names), n_rec))
        for i, name in enumerate(names):
            sig[name] = block[i]
        return block.T

    ST = rows("x", "y", "theta", "arc", "nu1", "nu2")
    ETA = rows("eta1", "eta2", "eta_dot1", "eta_dot2")
    V = rows("v1", "v2")
    TAUB = rows("tau_bar1", "tau_bar2")
    TAU = rows("tau_right", "tau_left")

    B = wn1.size if fractional else block
    chunk = B if fractional else max(block_steps, 1)
    status, reason = "completed", ""
    k = 0
    k_block = 0
    k_done = n_rec
    while k < n_rec:
        if far is not None and k and k % far.block == 0:
            far.block_done(hist, k)
        k_stop = min(n_rec, (k // chunk + 1) * chunk, (k // block_steps + 1) * block_steps)
        k_next, code = _kernel(
            k, k_stop, n, z, dt, dt / sim.substeps, sim.substeps,
            vd, vdd, td, noise, pm, pI, ph, geo, ytheta,
            fractional, ctl.compensator, switching, ctl.boundary_layer, ctl.lam, ctl.k1, ctl.k2,
            rbf.centres, rbf.inv_sigma2, rbf.input_scale, rbf.gain, w_hat,
            ctl.gamma_phi, phi, ctl.delta0, ctl.beta,
            definition, ramp, poly, hist, wn1, wn2, acc1, acc2, scale1, scale2,
            sim.tau_max, sim.sin_min, sim.state_max,
            log["s"], log["frac1"], log["frac2"], log["chi"], log["w_hat_norm"], log["mu_hat"], log["delta"],
            ST, ETA, V, TAUB, TAU, bad)
        if code == DONE:
            break
        if code != OK:
            k_done = k_next
            tt = t[min(k_next, n)]
            if code == NONFINITE_TAU:
                if k_next == 0:
                    raise FloatingPointError("controller returned a non-finite torque at t=0 s")
                reason = f"non-finite torque at t={t[k_next]:.6g} s"
            elif code == TAU_MAX:
                reason = (f"|wheel torque| {bad[0]:.4g} N m exceeds sim.tau_max={sim.tau_max:g} "
                          f"at t={t[k_next - 1]:.6g} s")
            elif code == NONFINITE_STATE:
                reason = f"non-finite state at t={tt:.6g} s"
            elif code == STATE_MAX:
                reason = f"|state| exceeds sim.state_max={sim.state_max:g} at t={tt:.6g} s"
            else:
                reason = (f"|sin theta| = {bad[0]:.3g} below sim.sin_min={sim.sin_min:g} "
                          f"(y_theta singularity) at t={tt:.6g} s")
            status = "diverged"
            break
        k = k_next
        if k % block_steps == 0 or k == n_rec:
            if on_block is not None and k > k_block:
                on_block(sig, k_block, k)
                k_block = k
            if should_stop is not None and should_stop() and k < n_rec:
                status, reason, k_done = "interrupted", f"stopped by request at t={t[k]:.6g} s", k
                break
    return sig, status, reason, k_done, k_block
