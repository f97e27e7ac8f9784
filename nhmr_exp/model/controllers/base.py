"""Common machinery of the RBF-network sliding mode controllers.

All variants compute, at each control instant ``t_k`` (eq. 17)::

    tau_bar = P^T B tau = W_hat^T xi(y) + K1 S + K2 sw(S) + chi

from the measured tracking errors ``eta = v_d - v`` and ``eta_dot`` and the
measured reduced velocity ``nu``; the simulation loop converts ``tau_bar``
to wheel torques with the known geometry (``tau = (P^T B)^{-1} tau_bar``).
They use no model of the mass properties.  A variant is one subclass that
fixes the sliding surface (:meth:`surface`) and whether the adaptive
compensator (16) is on (:attr:`compensator`).

Adaptive states (forward Euler at the control rate ``dt``):

* ``W_hat_dot = gamma_w xi S^T`` (19), in :class:`~nhmr_exp.model.neural.RBFNetwork`;
* ``phi_hat_dot = Lambda_phi H ||S||`` (20), ``H = [1, ||nu||, 1, 1]`` (15);
* ``delta(t) = delta0 exp(-beta t)`` (exact solution of ``delta_dot = -beta delta``).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from nhmr_exp.model.neural import RBFNetwork, make_centres

SWITCHING = ("sign", "sat", "tanh")


def _vec2(name: str, value, *, allow_zero: bool = False) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)).copy()
    ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if allow_zero else np.all(arr > 0))
    if not ok:
        allowed = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}={value!r}: every entry must be {allowed} (a number or 2 numbers)")
    return arr


class NeuralSlidingModeController:
    """Base class (not a variant itself): see the subclasses.

    Parameters
    ----------
    lam : float or 2 floats
        lambda = diag(lambda1, lambda2) > 0 of eq. (7) [1/s].
    k1 : float or 2 floats
        K1 = diag > 0 of eq. (17).
    k2 : float or 2 floats
        K2 = diag >= 0 of eq. (17) (switching gain).
    switching : {"sign", "sat", "tanh"}
        ``sign`` as in the paper; ``sat(S/phi)`` or ``tanh(S/phi)`` with the
        boundary layer ``boundary_layer`` = phi.
    boundary_layer : float
        phi > 0, in the units of S.
    rbf : mapping
        ``kind, n_nodes, low, high, levels, explicit`` for the centres (see
        :func:`nhmr_exp.model.neural.make_centres`), ``width`` (sigma), ``gain``
        (gamma_w) and ``input_scale`` (``{eta, eta_dot, frac1, frac2}``:
        divisors of each input family, default 1).
    gamma_phi : float or 4 floats
        Lambda_phi = diag >= 0 of eq. (20).
    phi0 : float or 4 floats
        phi_hat(0) >= 0.
    delta0 : float
        delta(0) > 0 of eq. (16).
    beta : float
        beta > 0 of eq. (16) [1/s].
    """

    #: whether the adaptive compensator chi (16) and phi_hat (20) are on
    compensator: bool = False
    #: number of network inputs
    n_in: int = 4

    def __init__(
        self,
        *,
        lam=(2.0, 2.0),
        k1=(20.0, 20.0),
        k2=(0.5, 0.5),
        switching: str = "sign",
        boundary_layer: float = 0.05,
        rbf: Mapping[str, Any] | None = None,
        gamma_phi=(1.0, 1.0, 1.0, 1.0),
        phi0=(0.0, 0.0, 0.0, 0.0),
        delta0: float = 1.0,
        beta: float = 1.0,
    ) -> None:
        self.lam = _vec2("controller.lam", lam)
        self.k1 = _vec2("controller.k1", k1)
        self.k2 = _vec2("controller.k2", k2, allow_zero=True)
        if switching not in SWITCHING:
            raise ValueError(f"controller.switching={switching!r}: must be one of {', '.join(SWITCHING)}")
        self.switching = switching
        self.boundary_layer = float(boundary_layer)
        if not (math.isfinite(self.boundary_layer) and self.boundary_layer > 0):
            raise ValueError(f"controller.boundary_layer={boundary_layer!r}: must be > 0")
        gp = np.broadcast_to(np.asarray(gamma_phi, dtype=float), (4,)).copy()
        if not np.all(np.isfinite(gp)) or np.any(gp < 0):
            raise ValueError(f"controller.gamma_phi={gamma_phi!r}: every entry must be >= 0 (1 or 4 numbers)")
        self.gamma_phi = gp
        p0 = np.broadcast_to(np.asarray(phi0, dtype=float), (4,)).copy()
        if not np.all(np.isfinite(p0)) or np.any(p0 < 0):
            raise ValueError(f"controller.phi0={phi0!r}: every entry must be >= 0 (1 or 4 numbers)")
        self.phi0 = p0
        self.delta0 = float(delta0)
        if not (math.isfinite(self.delta0) and self.delta0 > 0):
            raise ValueError(f"controller.delta0={delta0!r}: must be > 0")
        self.beta = float(beta)
        if not (math.isfinite(self.beta) and self.beta > 0):
            raise ValueError(f"controller.beta={beta!r}: must be > 0")
        rbf = dict(rbf or {})
        known = {"kind", "n_nodes", "low", "high", "levels", "explicit", "width", "gain", "input_scale"}
        unknown = set(rbf) - known
        if unknown:
            raise ValueError(
                f"controller.rbf: unknown key(s) {sorted(unknown)}; allowed: {', '.join(sorted(known))}"
            )
        width = rbf.pop("width", 2.0)
        gain = rbf.pop("gain", 1.0)
        input_scale = self._input_scale(rbf.pop("input_scale", None))
        centres = make_centres(n_in=self.n_in, **rbf)
        self.rbf = RBFNetwork(centres=centres, widths=width, n_out=2, gain=gain, input_scale=input_scale)
        self._dt = None
        self.log: dict[str, np.ndarray] = {}

    #: the signal families of the network input, in order (2 values each)
    input_families: tuple[str, ...] = ("eta", "eta_dot")

    def _input_scale(self, spec) -> np.ndarray:
        """Per-input divisor from ``{family: scale}`` (families absent from this
        variant's input are ignored; missing ones default to 1)."""
        all_families = ("eta", "eta_dot", "frac1", "frac2")
        spec = dict(spec or {})
        unknown = set(spec) - set(all_families)
        if unknown:
            raise ValueError(
                f"controller.rbf.input_scale: unknown key(s) {sorted(unknown)}; allowed: {', '.join(all_families)}"
            )
        out = []
        for fam in self.input_families:
            val = float(spec.get(fam, 1.0))
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"controller.rbf.input_scale.{fam}={val!r}: must be > 0")
            out += [val, val]
        return np.array(out)

    # -- to be provided by the variants -------------------------------------
    def _start_surface(self, eta0: np.ndarray, eta_dot0: np.ndarray) -> None:
        """Called at the first step with the measured initial errors."""

    def surface(self, eta: np.ndarray, eta_dot: np.ndarray):
        """Return ``(S, frac1, frac2, y)``: sliding variable, the fractional terms
        D^{alpha+1} eta and D^{alpha+2} eta (zeros for an integer surface) and
        the network input y."""
        raise NotImplementedError

    # -- common ---------------------------------------------------------------
    def reset(self, *, dt: float, n_steps: int) -> None:
        """Clear every adaptive state and allocate logs for ``n_steps`` steps."""
        self._dt = float(dt)
        self._n = int(n_steps)
        self.rbf.reset()
        self.phi_hat = self.phi0.copy()
        self._k = 0
        n = self._n
        self.log = {
            "s": np.zeros((n, 2)),
            "frac1": np.zeros((n, 2)),
            "frac2": np.zeros((n, 2)),
            "chi": np.zeros((n, 2)),
            "w_hat_norm": np.zeros(n),
            "mu_hat": np.zeros(n),
            "delta": np.zeros(n),
        }

    def _switch(self, s: np.ndarray) -> np.ndarray:
        if self.switching == "sign":
            return np.sign(s)
        if self.switching == "sat":
            return np.clip(s / self.boundary_layer, -1.0, 1.0)
        return np.tanh(s / self.boundary_layer)

    def step(self, eta: np.ndarray, eta_dot: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Control law (17) at the current instant; advances the adaptive states.

        Parameters
        ----------
        eta, eta_dot : ndarray (2,)
            Measured position and velocity tracking errors.
        nu : ndarray (2,)
            Measured reduced velocity v_dot (for H of eq. 15).

        Returns
        -------
        ndarray (2,)
            tau_bar = P^T B tau.
        """
        k = self._k
        dt = self._dt
        if k == 0:
            self._start_surface(eta, eta_dot)
        s, frac1, frac2, y = self.surface(eta, eta_dot)
        xi = self.rbf.features(y)
        tau_bar = self.rbf.output(xi) + self.k1 * s + self.k2 * self._switch(s)
        t = k * dt
        delta = self.delta0 * math.exp(-self.beta * t)
        ns = math.hypot(s[0], s[1])
        if self.compensator:
            nnu = math.hypot(nu[0], nu[1])
            H = np.array([1.0, nnu, 1.0, 1.0])
            mu = float(H @ self.phi_hat)                      # (15)
            chi = (mu * mu / (mu * ns + delta)) * s           # (16)
            tau_bar = tau_bar + chi
            self.phi_hat += dt * self.gamma_phi * H * ns      # (20)
        else:
            mu = 0.0
            chi = np.zeros(2)
        log = self.log
        log["s"][k] = s
        log["frac1"][k] = frac1
        log["frac2"][k] = frac2
        log["chi"][k] = chi
        log["w_hat_norm"][k] = np.linalg.norm(self.rbf.w_hat)
        log["mu_hat"][k] = mu
        log["delta"][k] = delta
        self.rbf.update(xi, s, dt)                            # (19)
        self._k = k + 1
        return tau_bar


class FractionalSurfaceMixin:
    """Fractional-order sliding surface (7): ``S = D^{alpha+1} eta + eta_dot + lam eta``.

    The fractional derivatives come from online GL operators
    (:class:`~nhmr_exp.model.fractional.GLDerivative`): ``definition="ramped"``
    (default) differentiates ``rho(t) eta(t)`` with a quintic fade-in over
    ``ramp_s``; ``"caputo"`` removes the Taylor polynomial
    ``eta(0) + eta_dot(0) t`` built from the measured initial errors (the
    ``eta_ddot(0)`` term of order alpha + 2 cannot be measured, so its mild
    ``t^{-alpha}`` start-up term remains); ``"gl"`` is the paper's plain GL.
    """

    n_in = 8
    input_families = ("eta", "eta_dot", "frac1", "frac2")

    def _init_fractional(self, alpha: float, definition: str, memory_s: float | None,
                         ramp_s: float = 0.5) -> None:
        self.ramp_s = float(ramp_s)
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0):
            raise ValueError(f"controller.ramp_s={ramp_s!r}: must be > 0 [s]")
        from nhmr_exp.model.fractional import DEFINITIONS

        alpha = float(alpha)
        if not (0.0 < alpha < 1.0):
            raise ValueError(f"controller.alpha={alpha!r}: must lie in the open interval (0, 1)")
        if definition not in DEFINITIONS:
            raise ValueError(f"controller.definition={definition!r}: must be one of {', '.join(DEFINITIONS)}")
        if memory_s is not None and not (math.isfinite(memory_s) and memory_s > 0):
            raise ValueError(f"controller.memory_s={memory_s!r}: must be > 0 or null (full memory)")
        self.alpha = alpha
        self.definition = definition
        self.memory_s = memory_s

    def _start_surface(self, eta0, eta_dot0):
        from nhmr_exp.model.fractional import GLDerivative

        if self.memory_s is not None and self.memory_s < self._dt:
            raise ValueError(
                f"controller.memory_s={self.memory_s!r}: shorter than one control period dt={self._dt}"
            )
        initial = [np.array(eta0, dtype=float), np.array(eta_dot0, dtype=float)]
        kw = dict(dt=self._dt, n_max=self._n, width=2, definition=self.definition, ramp_s=self.ramp_s,
                  initial=initial if self.definition == "caputo" else None, memory_s=self.memory_s)
        self._d1 = GLDerivative(order=self.alpha + 1.0, **kw)
        self._d2 = GLDerivative(order=self.alpha + 2.0, **kw)

    def surface(self, eta, eta_dot):
        frac1 = self._d1.push(eta)
        frac2 = self._d2.push(eta)
        s = frac1 + eta_dot + self.lam * eta
        y = np.concatenate([eta, eta_dot, frac1, frac2])
        return s, frac1, frac2, y
