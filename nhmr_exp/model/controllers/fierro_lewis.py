"""Baseline: the neural-network backstepping controller of Fierro & Lewis (1998).

    R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot using neural networks",
    IEEE Trans. Neural Networks 9(4):589-600, 1998.

Backstepping in two loops.  **Kinematic loop**: the auxiliary velocity control of Fierro & Lewis
is the Kanayama law on the pose error in the robot frame,
``v_c = [v_r cos e3 + k1 e1,  omega_r + k2 v_r e2 + k3 v_r sin e3]``; the project computes it
once, in the guidance (:func:`nhmr_exp.model.guidance.kanayama_step`, ``guidance=kinematic``,
``k1, k2, k3 = guidance.kx, ky, ktheta``), and hands this controller ``eta_dot = v_c - nu`` and
``acc = v_c'``.  This class is the **torque loop**: a two-layer network estimates

    f(x) = M_bar v_c' + V_bar v_c + F_bar,     x = [1, nu, v_c, v_c']   (7 inputs, 1 = threshold)

and the control is::

    tau_bar = W_hat^T sigma(V_hat^T x) + K4 e_c - gamma,   gamma = -K_Z (||Z_hat||_F + Z_B) e_c

with ``Z_hat = diag(W_hat, V_hat)`` (the robustifying term of Lewis, Yesildirek & Liu 1996) and
the weight tuning with e-modification (Narendra & Annaswamy 1987; Fierro & Lewis's theorem)::

    W_hat' = F sigma_hat e_c^T - F sigma_hat' V_hat^T x e_c^T - kappa F ||e_c|| W_hat
    V_hat' = G x (sigma_hat'^T W_hat e_c)^T                   - kappa G ||e_c|| V_hat

``sigma`` is the logistic function on the L hidden neurons, augmented by a constant 1 (the
output threshold), so ``sigma_hat`` has L + 1 entries and ``sigma_hat'`` is its (L+1) x L
Jacobian (first row zero).  ``V_hat(0)`` is drawn uniformly from ``[-init_scale, init_scale]``
with a fixed seed (the paper: random), ``W_hat(0) = 0``.  Forward Euler at the control period,
the right-hand sides evaluated with the weights of the same instant.

**Our choices** (docs/controllers.md): the velocity error is ``e_c = eta_dot + lam eta``, the
project's inner-loop convention (every controller also feeds back the integral of the
velocity error, ``eta = v_d - v`` with ``v_d = integral of nu_d``); ``lam = 0`` is the paper's
``e_c = v_c - nu`` exactly, and without guidance ``v_c = v_d_dot + lam eta`` is the backstepping
kinematic law of the reduced coordinates (an integrator).  ``K4`` is the shared ``gains.k1``,
``lam`` the shared ``gains.lam``; F, G, kappa (``gains.fl``, tuned by the fair comparison) and L,
K_Z, Z_B (conf/controller/fierro_lewis.yaml) are ours: the paper's values were not available to us.

The law is a two-layer network, not a branch of the compiled ``law_step``; :meth:`FierroLewis.step`
calls the compiled function :func:`fl_step` of this module, on the reference loop
(``sim.engine=auto`` says so in one WARNING).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from nhmr_exp.model.controllers.base import _vec2
from nhmr_exp.model.controllers.law import njit
from nhmr_exp.model.signals import allocate_log

__all__ = ["FierroLewis", "fl_step", "INPUT_FAMILIES"]

#: the signal families of the network input after the threshold 1, in order (2 values each)
INPUT_FAMILIES: tuple[str, ...] = ("nu", "v_c", "v_c_dot")
#: most hidden neurons accepted (the law is O(L) per step; more is a typo)
MAX_HIDDEN = 1000


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def fl_step(ec1, ec2, x, w_hat, v_hat, sig, arg, k4, kz, zb, kappa, gw, gv, dt):
    """One control instant of the torque loop; updates ``w_hat`` and ``v_hat`` in place.

    Parameters
    ----------
    ec1, ec2 : float
        Velocity tracking error e_c [m/s, rad/s].
    x : ndarray (n_in,)
        Network input, ``x[0] = 1`` (threshold), the rest scaled.
    w_hat : ndarray (L+1, 2)
        Output-layer weights W_hat (row 0: the output threshold).
    v_hat : ndarray (n_in, L)
        Input-layer weights V_hat (row 0: the hidden thresholds).
    sig, arg : ndarray (L+1,), (L,)
        Scratch: sigma_hat and V_hat^T x.
    k4 : ndarray (2,)
        K4 = diag [N s/m, N m s/rad].
    kz, zb, kappa, gw, gv : float
        K_Z, Z_B, kappa, F = gw I, G = gv I.
    dt : float
        Control period [s].

    Returns
    -------
    (tau_bar1 [N], tau_bar2 [N m], f_hat1, f_hat2, -gamma1, -gamma2, ||Z_hat||_F)
    """
    n_in, n_h = v_hat.shape
    sig[0] = 1.0
    for j in range(n_h):
        a = 0.0
        for i in range(n_in):
            a += v_hat[i, j] * x[i]
        arg[j] = a
        sig[j + 1] = 1.0 / (1.0 + math.exp(-a))
    f1 = 0.0
    f2 = 0.0
    zn = 0.0
    for i in range(n_h + 1):
        f1 += sig[i] * w_hat[i, 0]
        f2 += sig[i] * w_hat[i, 1]
        zn += w_hat[i, 0] * w_hat[i, 0] + w_hat[i, 1] * w_hat[i, 1]
    for i in range(n_in):
        for j in range(n_h):
            zn += v_hat[i, j] * v_hat[i, j]
    zn = math.sqrt(zn)
    g = kz * (zn + zb)  # -gamma = K_Z (||Z||_F + Z_B) e_c
    r1 = g * ec1
    r2 = g * ec2
    tb1 = f1 + k4[0] * ec1 + r1
    tb2 = f2 + k4[1] * ec2 + r2
    ne = math.hypot(ec1, ec2)
    # V_hat' = G x (sigma'^T W e_c)^T - kappa G ||e_c|| V_hat  (with W of this instant)
    for j in range(n_h):
        d = sig[j + 1] * (1.0 - sig[j + 1])
        b = d * (w_hat[j + 1, 0] * ec1 + w_hat[j + 1, 1] * ec2)
        for i in range(n_in):
            v_hat[i, j] += dt * gv * (x[i] * b - kappa * ne * v_hat[i, j])
    # W_hat' = F (sigma - sigma' V^T x) e_c^T - kappa F ||e_c|| W_hat  (row 0: sigma' = 0)
    for i in range(n_h + 1):
        c = sig[i]
        if i > 0:
            c -= sig[i] * (1.0 - sig[i]) * arg[i - 1]
        w_hat[i, 0] += dt * gw * (c * ec1 - kappa * ne * w_hat[i, 0])
        w_hat[i, 1] += dt * gw * (c * ec2 - kappa * ne * w_hat[i, 1])
    return tb1, tb2, f1, f2, r1, r2, zn


def _number(name: str, value, *, low: float = 0.0, strict: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    ok = math.isfinite(v) and (v > low if strict else v >= low)
    if not ok:
        raise ValueError(f"{name}={value!r}: must be {'>' if strict else '>='} {low:g}")
    return v


class FierroLewis:
    """Fierro & Lewis (1998) neural-network torque loop behind the kinematic guidance.

    Parameters
    ----------
    k4 : float or 2 floats
        K4 = diag > 0, gain on the velocity error [N s/m, N m s/rad].
    lam : float or 2 floats
        >= 0 [1/s]: ``e_c = eta_dot + lam eta`` (0: the paper's ``e_c = v_c - nu``).
    hidden : int
        L, number of hidden (sigmoid) neurons, 1..1000.
    gain_w : float
        F = gain_w I > 0, learning rate of the output layer W_hat.
    gain_v : float
        G = gain_v I > 0, learning rate of the input layer V_hat.
    kappa : float
        e-modification gain >= 0 (0: plain backpropagation-like tuning, no bound on the weights).
    kz : float
        K_Z >= 0 of the robustifying term [N s/m per unit of ||Z||].
    zb : float
        Z_B >= 0, the assumed bound on the ideal weights ||Z||_F.
    input_scale : mapping
        ``{nu, v_c, v_c_dot}``: divisors > 0 of each input family (default 1).
    init_scale : float
        > 0: V_hat(0) is uniform on [-init_scale, init_scale].
    init_seed : int
        >= 0: seed of V_hat(0) (a fixed part of the controller, not run noise).
    """

    #: the loop passes ``acc`` (= v_c', the guidance's derivative) only to controllers with this;
    #: the law uses no model of the robot
    uses_model = True

    def __init__(
        self,
        *,
        k4=(50.0, 50.0),
        lam=(2.0, 2.0),
        hidden: int = 10,
        gain_w: float = 1000.0,
        gain_v: float = 10.0,
        kappa: float = 0.1,
        kz: float = 0.1,
        zb: float = 10.0,
        input_scale: Mapping[str, float] | None = None,
        init_scale: float = 1.0,
        init_seed: int = 0,
    ) -> None:
        self.k4 = _vec2("controller.k4", k4)
        self.lam = _vec2("controller.lam", lam, allow_zero=True)
        if isinstance(hidden, bool) or not isinstance(hidden, (int, np.integer)) or not 1 <= hidden <= MAX_HIDDEN:
            raise ValueError(f"controller.hidden={hidden!r}: must be a whole number in 1..{MAX_HIDDEN}")
        self.hidden = int(hidden)
        self.gain_w = _number("controller.gain_w", gain_w)
        self.gain_v = _number("controller.gain_v", gain_v)
        self.kappa = _number("controller.kappa", kappa, strict=False)
        self.kz = _number("controller.kz", kz, strict=False)
        self.zb = _number("controller.zb", zb, strict=False)
        self.init_scale = _number("controller.init_scale", init_scale)
        if isinstance(init_seed, bool) or not isinstance(init_seed, (int, np.integer)) or init_seed < 0:
            raise ValueError(f"controller.init_seed={init_seed!r}: must be a whole number >= 0")
        self.init_seed = int(init_seed)
        spec = dict(input_scale or {})
        unknown = set(spec) - set(INPUT_FAMILIES)
        if unknown:
            raise ValueError(
                f"controller.input_scale: unknown key(s) {sorted(unknown)}; allowed: {', '.join(INPUT_FAMILIES)}"
            )
        scale = [1.0]  # the threshold input
        for fam in INPUT_FAMILIES:
            s = _number(f"controller.input_scale.{fam}", spec.get(fam, 1.0))
            scale += [s, s]
        self.inv_scale = 1.0 / np.array(scale)
        self.n_in = self.inv_scale.size
        self.log: dict[str, np.ndarray] = {}
        self.reset(dt=1e-3, n_steps=1)

    # -- the controller protocol ---------------------------------------------------------
    def check_settings(self, *, dt: float, duration: float) -> None:
        """Nothing depends on the horizon; the control period must be positive."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"sim.dt={dt!r}: must be > 0 [s]")

    def reset(self, *, dt: float, n_steps: int, robot=None) -> None:
        """W_hat = 0, V_hat = its seeded start, logs for ``n_steps`` instants (``robot`` unused)."""
        self.check_settings(dt=dt, duration=dt * max(n_steps - 1, 1))
        self._dt = float(dt)
        self._k = 0
        rng = np.random.default_rng(self.init_seed)
        self.v_hat = rng.uniform(-self.init_scale, self.init_scale, size=(self.n_in, self.hidden))
        self.w_hat = np.zeros((self.hidden + 1, 2))
        self._x = np.zeros(self.n_in)
        self._sig = np.zeros(self.hidden + 1)
        self._arg = np.zeros(self.hidden)
        self.log = allocate_log(int(n_steps))
        self.f_hat = np.zeros(2)

    def why_not_compiled(self) -> str | None:
        return (
            "the Fierro-Lewis two-layer network is not a law of the compiled law_step; "
            "its step() calls its own compiled function on the reference loop"
        )

    def compiled_law(self) -> None:
        """No compiled form (see :meth:`why_not_compiled`)."""
        return None

    def step(
        self, eta: np.ndarray, eta_dot: np.ndarray, nu: np.ndarray, *, theta: float = 0.0, acc=(0.0, 0.0)
    ) -> np.ndarray:
        """Control law at the current instant; advances W_hat, V_hat.

        Parameters
        ----------
        eta, eta_dot : ndarray (2,)
            Measured ``v_d - v`` [m, rad] and ``nu_d - nu`` [m/s, rad/s] (``nu_d = v_c`` under
            ``guidance=kinematic``).
        nu : ndarray (2,)
            Measured reduced velocity [m/s, rad/s].
        theta : float
            Unused.
        acc : 2 floats
            ``nu_d'`` [m/s^2, rad/s^2] (the guidance's v_c').

        Returns
        -------
        ndarray (2,)
            tau_bar = P^T B tau [N, N m].
        """
        lam = self.lam
        ec1 = float(eta_dot[0]) + lam[0] * float(eta[0])
        ec2 = float(eta_dot[1]) + lam[1] * float(eta[1])
        n1, n2 = float(nu[0]), float(nu[1])
        x, s = self._x, self.inv_scale
        x[0] = 1.0
        x[1], x[2] = n1 * s[1], n2 * s[2]
        x[3], x[4] = (n1 + ec1) * s[3], (n2 + ec2) * s[4]  # v_c = nu + e_c
        x[5] = (float(acc[0]) + lam[0] * float(eta_dot[0])) * s[5]  # v_c' = nu_d' + lam eta_dot
        x[6] = (float(acc[1]) + lam[1] * float(eta_dot[1])) * s[6]
        tb1, tb2, f1, f2, r1, r2, zn = fl_step(
            ec1,
            ec2,
            x,
            self.w_hat,
            self.v_hat,
            self._sig,
            self._arg,
            self.k4,
            self.kz,
            self.zb,
            self.kappa,
            self.gain_w,
            self.gain_v,
            self._dt,
        )
        k = self._k
        log = self.log
        if k < log["s"].shape[0]:
            log["s"][k] = (ec1, ec2)
            log["chi"][k] = (r1, r2)
            log["w_hat_norm"][k] = zn
        self.f_hat[:] = (f1, f2)
        self._k = k + 1
        return np.array([tb1, tb2])
