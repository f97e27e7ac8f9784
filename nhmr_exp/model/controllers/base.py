"""Common machinery of the controllers.

Every built-in controller is a thin, validated front of one compiled law
(:func:`nhmr_exp.model.controllers.law.law_step`): its constructor checks the
gains, :meth:`CompiledController.reset` builds the law's record (parameters
and adaptive state in small arrays) and :meth:`CompiledController.step` calls
the compiled law.  The compiled closed loop (:mod:`nhmr_exp.model.fast`) calls
the same function from its kernel, with the record of
:meth:`CompiledController.compiled_law`: that method is how a controller
declares its compiled form (there is no registry).  A controller without it,
or a subclass that overrides ``step()``, runs on the reference loop (with a
WARNING, see :func:`nhmr_exp.model.simulate.resolve_engine`).

The RBF sliding mode variants compute, at each control instant ``t_k`` (eq. 17)::

    tau_bar = P^T B tau = W_hat^T xi(y) + K1 S + K2 sw(S) + chi

from the measured tracking errors ``eta = v_d - v`` and ``eta_dot`` and the
measured reduced velocity ``nu``; the simulation loop converts ``tau_bar``
to wheel torques with the known geometry (``tau = (P^T B)^{-1} tau_bar``).
They use no model of the mass properties.  A variant is one subclass that
fixes the sliding surface and whether the adaptive compensator (16) is on
(:attr:`compensator`).

Adaptive states (forward Euler at the control rate ``dt``):

* ``W_hat_dot = gamma_w xi S^T`` (19);
* ``phi_hat_dot = Lambda_phi H ||S||`` (20), ``H = [1, ||nu||, 1, 1]`` (15);
* or, for both, a bounded variant chosen by ``adaptation`` (docs/controllers.md,
  :mod:`nhmr_exp.model.controllers.law`);
* ``delta(t) = delta0 exp(-beta t)`` (exact solution of ``delta_dot = -beta delta``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from nhmr_exp.model.controllers.law import (
    ADAPTATION_CODES,
    DEFINITION_CODES,
    HAVE_NUMBA,
    INTEGRAL_SURFACE,
    NEURAL,
    PAPER_SURFACE,
    SWITCHING_CODES,
    Law,
    law_step,
)
from nhmr_exp.model.neural import RBFNetwork, make_centres
from nhmr_exp.model.signals import LAW_LOG_FIELDS, allocate_log

if TYPE_CHECKING:
    from nhmr_exp.model.fractional import FarField

log = logging.getLogger(__name__)

SWITCHING = tuple(SWITCHING_CODES)
ADAPTATIONS = tuple(ADAPTATION_CODES)
#: anti-windup of the adaptive states: none, or frozen while a wheel torque saturates (law.py)
ANTIWINDUP = ("none", "freeze")
#: the fractional sliding surfaces: (7) as printed, or the fractional-integral surface
SURFACES = {"paper": PAPER_SURFACE, "integral": INTEGRAL_SURFACE}
#: the start-up treatments of the GL sums and the band-limited operator
DEFINITIONS = tuple(DEFINITION_CODES)
#: the law recommended for runs longer than the paper's horizon (docs/controllers.md, measured)
RECOMMENDED_ADAPTATION = "sigma"
#: [s] the horizon of the paper scenario (conf/sim/default.yaml, Table 1)
PAPER_HORIZON_S = 20.0
#: [s] measured divergence time of fosmc_rbf under ``paper`` on the default scenario
#: (``nhmr-exp run gains.adaptation=paper sim.duration=400 log=off``, docs/controllers.md)
PAPER_DIVERGENCE_S = 169.4
#: lags of the GL sums summed directly at every step; the far history goes by blocked FFT
GL_BLOCK = 256


def _vec(name: str, value, n: int, *, allow_zero: bool = False) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (ValueError, TypeError):
        arr = np.full(n, np.nan)
    ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if allow_zero else np.all(arr > 0))
    if not ok:
        allowed = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}={value!r}: every entry must be {allowed} (1 or {n} numbers)")
    return arr


def _vec2(name: str, value, *, allow_zero: bool = False) -> np.ndarray:
    return _vec(name, value, 2, allow_zero=allow_zero)


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}={value!r}: must be > 0")
    return v


def make_law(log: Mapping[str, np.ndarray], *, dt: float, **fields) -> Law:
    """A :class:`Law` record with every field this law does not use set to a neutral value
    (the types stay the same for every controller, so the kernel compiles once)."""
    z1, z2 = np.zeros(1), np.zeros((1, 2))
    base: dict[str, Any] = dict(
        kind=NEURAL,
        fractional=0,
        definition=0,
        compensator=0,
        switching=0,
        adaptation=0,
        dt=float(dt),
        bl=1.0,
        delta0=1.0,
        beta=1.0,
        dz_width=1.0,
        sigma=0.0,
        sigma_w=0.0,
        kappa=0.0,
        kappa_w=0.0,
        w_max=1.0,
        lam=np.ones(2),
        lam2=np.zeros(2),
        k1=np.zeros(2),
        k2=np.zeros(2),
        kp=np.zeros(2),
        kd=np.zeros(2),
        centres=np.zeros((0, 4)),
        inv_sigma2=np.zeros(0),
        in_scale=np.ones(4),
        gain=0.0,
        w_hat=np.zeros((0, 2)),
        yv=None,
        xi=None,
        gamma_phi=np.zeros(4),
        phi=np.zeros(4),
        phi_max=np.full(4, np.inf),
        ramp=z1,
        poly=np.zeros((2, 2)),
        hist=z2,
        wn1=z1,
        wn2=z1,
        acc1=z2,
        acc2=z2,
        ou_sos=np.zeros((2, 1, 6)),
        ou_st=np.zeros((2, 2, 1, 2)),
        aw_lim=0.0,
        aw_geo=np.zeros(3),
        scale1=0.0,
        scale2=0.0,
        model=np.zeros(9),
        **{name: log[key] for key, name in LAW_LOG_FIELDS.items()},
    )
    base.update(fields)
    for key in ("kind", "fractional", "definition", "compensator", "switching", "adaptation"):
        base[key] = int(base[key])
    for key in ("bl", "delta0", "beta", "dz_width", "sigma", "sigma_w", "kappa", "kappa_w", "w_max", "aw_lim"):
        base[key] = float(base[key])
    for key in ("gain", "scale1", "scale2"):
        base[key] = float(base[key])
    base["yv"] = np.zeros(base["in_scale"].size)
    base["xi"] = np.zeros(base["centres"].shape[0])
    return Law(
        **{k: (np.ascontiguousarray(v, dtype=float) if isinstance(v, np.ndarray) else v) for k, v in base.items()}
    )


class CompiledController:
    """Base of the controllers whose law is :func:`~nhmr_exp.model.controllers.law.law_step`.

    Subclasses implement :meth:`_make_law`; the rest is common.
    """

    #: True if :meth:`reset` needs the plant (``robot=``) for a nominal model
    uses_model: bool = False
    #: the far history of the GL sums (fractional surfaces only; set by the law's builder)
    _far: FarField | None

    # -- to be provided by the subclasses -----------------------------------
    def _make_law(self, dt: float, n_steps: int, robot) -> Law:
        raise NotImplementedError

    # -- common ---------------------------------------------------------------
    def check_settings(self, *, dt: float, duration: float) -> None:
        """Raise ``ValueError`` (one line naming the key) if the controller cannot run with
        control period ``dt`` [s] over ``duration`` [s].  The one place of these checks:
        :meth:`reset` calls it, and so should a composition root before it builds a run."""

    def reset(self, *, dt: float, n_steps: int, robot=None) -> None:
        """Clear every adaptive state, allocate logs for ``n_steps`` control instants and build
        the compiled law's record (``robot``: the plant, for model-based controllers only)."""
        self.check_settings(dt=dt, duration=(n_steps - 1) * dt if n_steps > 1 else dt)
        self._dt = float(dt)
        self._n = int(n_steps)
        self._k = 0
        self.log = allocate_log(self._n)
        self._far = None
        self._far_k = 0
        self._law = self._make_law(self._dt, self._n, robot)

    def long_run_warning(self, duration: float) -> str | None:
        """A WARNING line for a run of ``duration`` [s] with these settings, or ``None``
        (logged by :func:`nhmr_exp.model.simulate.simulate` before the run)."""
        return None

    def why_not_compiled(self) -> str | None:
        """``None`` if the compiled loop runs this controller exactly, else the reason."""
        if not HAVE_NUMBA:
            return "numba is not installed"
        cls = type(self)
        if cls.step is not CompiledController.step:
            return f"{cls.__name__} overrides step(), which the compiled loop does not call"
        return None

    def compiled_law(self) -> Law:
        """The record the compiled law reads and updates (valid after :meth:`reset`)."""
        return self._law

    def far_update(self, k: int) -> None:
        """Before instant ``k``: add the far history of the GL sums (a FarField block) when
        ``k`` is a block boundary.  Idempotent per ``k``; no-op for integer surfaces."""
        far = self._far
        if far is not None and k and k % far.block == 0 and k > self._far_k:
            far.block_done(self._law.hist, k)
            self._far_k = k

    @property
    def chunk_steps(self) -> int | None:
        """The compiled loop must call :meth:`far_update` at multiples of this (or ``None``)."""
        return None if self._far is None else self._far.block

    def step(
        self, eta: np.ndarray, eta_dot: np.ndarray, nu: np.ndarray, *, theta: float = 0.0, acc=(0.0, 0.0)
    ) -> np.ndarray:
        """Control law at the current instant; advances the adaptive states.

        Parameters
        ----------
        eta, eta_dot : ndarray (2,)
            Measured position and velocity tracking errors.
        nu : ndarray (2,)
            Measured reduced velocity v_dot (H of eq. 15; the nominal model of CTC).
        theta : float
            Measured heading [rad] (model-based controllers only).
        acc : 2 floats
            Reference acceleration v_d_ddot (model-based controllers only).

        Returns
        -------
        ndarray (2,)
            tau_bar = P^T B tau.
        """
        k = self._k
        self.far_update(k)
        tb = law_step(
            k,
            float(eta[0]),
            float(eta[1]),
            float(eta_dot[0]),
            float(eta_dot[1]),
            float(nu[0]),
            float(nu[1]),
            float(theta),
            float(acc[0]),
            float(acc[1]),
            self._law,
            self._law.yv,
            self._law.xi,
        )
        self._k = k + 1
        return np.array(tb)


class NeuralSlidingModeController(CompiledController):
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
    adaptation : {"paper", "emod", "sigma", "projection", "deadzone"}
        Update of W_hat (19), phi_hat (20) and chi (16): ``paper`` as printed (unbounded);
        the others bound every adaptive state (docs/controllers.md).  Without the
        compensator only W_hat is adapted.
    kappa_w, kappa_phi : float
        kappa > 0 of ``emod``: leakage ``kappa ||S||`` of W_hat and of phi_hat [1 / units of
        W_hat, phi_hat]; at rest ``||W_hat||_F <= ||xi|| / kappa_w``, ``phi_hat_i <= H_i / kappa_phi``.
    sigma_w, sigma_phi : float
        sigma > 0 of ``sigma``: leakage of W_hat and of phi_hat [units of ||S||]; the Euler step
        is stable only for ``dt gamma sigma < 2`` (refused otherwise, :meth:`check_settings`).
    w_max : float
        W_max > 0 of ``projection`` and ``deadzone``: bound of ||W_hat||_F [N, N m].
    phi_max : float or 4 floats
        Upper bounds > 0 of phi_hat for ``projection`` and ``deadzone``.
    deadzone : float
        eps > 0 [units of S] of ``deadzone``: boundary layer of chi and dead zone of W_hat and phi_hat.
    antiwindup : {"none", "freeze"}
        ``freeze``: W_hat and phi_hat are not updated at a control instant whose command saturates
        a wheel (``|tau_i| > robot.tau_limit``; conditional integration, law.py); no effect
        without a torque limit.
    """

    #: whether the adaptive compensator chi (16) and phi_hat (20) are on
    compensator: bool = False
    #: whether the RBF network (11)-(12), (19) is on
    network: bool = True
    #: number of network inputs
    n_in: int = 4
    #: the signal families of the network input, in order (2 values each)
    input_families: tuple[str, ...] = ("eta", "eta_dot")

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
        adaptation: str = "paper",
        kappa_w: float = 0.03,
        kappa_phi: float = 0.3,
        sigma_w: float = 1e-3,
        sigma_phi: float = 0.05,
        w_max: float = 14.0,
        phi_max=1.0,
        deadzone: float = 0.05,
        antiwindup: str = "none",
    ) -> None:
        self.lam = _vec2("controller.lam", lam)
        self.k1 = _vec2("controller.k1", k1)
        self.k2 = _vec2("controller.k2", k2, allow_zero=True)
        if switching not in SWITCHING:
            raise ValueError(f"controller.switching={switching!r}: must be one of {', '.join(SWITCHING)}")
        self.switching = switching
        self.boundary_layer = _positive("controller.boundary_layer", boundary_layer)
        self.gamma_phi = _vec("controller.gamma_phi", gamma_phi, 4, allow_zero=True)
        self.phi0 = _vec("controller.phi0", phi0, 4, allow_zero=True)
        self.delta0 = _positive("controller.delta0", delta0)
        self.beta = _positive("controller.beta", beta)
        if adaptation not in ADAPTATIONS:
            raise ValueError(f"controller.adaptation={adaptation!r}: must be one of {', '.join(ADAPTATIONS)}")
        self.adaptation = adaptation
        self.kappa_w = _positive("controller.kappa_w", kappa_w)
        self.kappa_phi = _positive("controller.kappa_phi", kappa_phi)
        self.sigma_w = _positive("controller.sigma_w", sigma_w)
        self.sigma_phi = _positive("controller.sigma_phi", sigma_phi)
        self.w_max = _positive("controller.w_max", w_max)
        self.phi_max = _vec("controller.phi_max", phi_max, 4)
        self.deadzone = _positive("controller.deadzone", deadzone)
        if antiwindup not in ANTIWINDUP:
            raise ValueError(f"controller.antiwindup={antiwindup!r}: must be one of {', '.join(ANTIWINDUP)}")
        self.antiwindup = antiwindup
        if adaptation in ("projection", "deadzone") and np.any(self.phi0 > self.phi_max):
            raise ValueError(f"controller.phi0={phi0!r}: must lie in [0, controller.phi_max={phi_max!r}]")
        rbf = dict(rbf or {})
        known = {"kind", "n_nodes", "low", "high", "levels", "explicit", "width", "gain", "input_scale"}
        unknown = set(rbf) - known
        if unknown:
            raise ValueError(f"controller.rbf: unknown key(s) {sorted(unknown)}; allowed: {', '.join(sorted(known))}")
        width = rbf.pop("width", 2.0)
        gain = rbf.pop("gain", 1.0)
        input_scale = self._input_scale(rbf.pop("input_scale", None))
        if self.network:
            centres = make_centres(n_in=self.n_in, **rbf)
        else:
            centres = np.zeros((0, self.n_in))
        self.rbf = RBFNetwork(
            centres=centres, widths=width, n_out=2, gain=gain, input_scale=input_scale, allow_empty=not self.network
        )
        self.phi_hat = self.phi0.copy()
        self.log: dict[str, np.ndarray] = {}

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

    def check_settings(self, *, dt: float, duration: float) -> None:
        if self.adaptation == "sigma":  # Euler step of x_dot = -gamma sigma x: |1 - dt gamma sigma| < 1
            checks = [("sigma_w", self.sigma_w, "rbf.gain", self.rbf.gain)]
            if self.compensator:
                checks.append(("sigma_phi", self.sigma_phi, "gamma_phi", float(np.max(self.gamma_phi))))
            for key, sg, gkey, gam in checks:
                if dt * gam * sg >= 2.0:
                    raise ValueError(
                        f"controller.{key}={sg!r}: the Euler step needs dt*gamma*sigma < 2, here "
                        f"{dt:g} s * {gkey} {gam:g} * {sg:g} = {dt * gam * sg:g}"
                    )
        self._check_surface(dt=dt, duration=duration)

    def _check_surface(self, *, dt: float, duration: float) -> None:
        """Checks of the sliding surface (none for the integer surface)."""

    def long_run_warning(self, duration: float) -> str | None:
        """A warning for a run of ``duration`` [s] under the paper's unbounded law, else ``None``
        (none for a controller with nothing adaptive: no network and no compensator)."""
        adapts = self.rbf.n_nodes > 0 or self.compensator
        if not adapts or self.adaptation != "paper" or duration <= PAPER_HORIZON_S * (1 + 1e-9):
            return None
        return (
            f"gains.adaptation=paper over sim.duration={duration:g} s (the paper's horizon is "
            f"{PAPER_HORIZON_S:g} s): eqs. (19)-(20) as printed are unbounded (the proposed controller's "
            f"default run diverges at t = {PAPER_DIVERGENCE_S:g} s, measured); use gains.adaptation={RECOMMENDED_ADAPTATION} "
            "for long runs (docs/controllers.md)"
        )

    @property
    def uses_model(self) -> bool:  # type: ignore[override]  # a class constant elsewhere
        """Anti-windup needs the plant's torque limit and known wheel geometry at reset."""
        return self.antiwindup != "none"

    def reset(self, *, dt: float, n_steps: int, robot=None) -> None:
        self.rbf.reset()
        self.phi_hat = self.phi0.copy()
        super().reset(dt=dt, n_steps=n_steps, robot=robot)

    def _surface_law(self, dt: float, n_steps: int) -> dict:
        """Fields of the Law record for the sliding surface (integer surface here)."""
        return {}

    def _antiwindup_law(self, robot) -> dict:
        """Fields of the Law record for the anti-windup: the torque limit [N m] (0: off) and the
        known geometry ``[r, b, y_theta]`` of ``tau = (P^T B)^{-1} tau_bar``."""
        if self.antiwindup == "none":
            return {}
        if robot is None:
            raise ValueError("controller.antiwindup='freeze': reset needs robot= (its torque limit)")
        lim = float(getattr(robot, "tau_limit", None) or 0.0)
        geo = robot.params_at(0.0)
        return dict(aw_lim=lim, aw_geo=np.array([geo.r, geo.b, 1.0 if robot.reduction == "y_theta" else 0.0]))

    def _make_law(self, dt: float, n_steps: int, robot) -> Law:
        rbf = self.rbf
        return make_law(
            self.log,
            dt=dt,
            switching=SWITCHING_CODES[self.switching],
            bl=self.boundary_layer,
            compensator=int(self.compensator),
            adaptation=ADAPTATION_CODES[self.adaptation],
            dz_width=self.deadzone,
            sigma=self.sigma_phi,
            sigma_w=self.sigma_w,
            kappa=self.kappa_phi,
            kappa_w=self.kappa_w,
            w_max=self.w_max,
            phi_max=self.phi_max,
            delta0=self.delta0,
            beta=self.beta,
            lam=self.lam,
            k1=self.k1,
            k2=self.k2,
            centres=rbf.centres,
            inv_sigma2=rbf.inv_sigma2,
            in_scale=rbf.input_scale,
            gain=rbf.gain,
            w_hat=rbf.w_hat,
            gamma_phi=self.gamma_phi,
            phi=self.phi_hat,
            **self._antiwindup_law(robot),
            **self._surface_law(dt, n_steps),
        )


class FractionalSurfaceMixin:
    """Fractional-order sliding surface: (7) ``S = D^{alpha+1} eta + eta_dot + lam eta``
    (``surface="paper"``; network input ``[eta, eta_dot, D^{alpha+1} eta, D^{alpha+2} eta]``), or
    the fractional-integral surface ``S = eta_dot + lam eta + lam2 D^{alpha-1} eta``
    (``surface="integral"``; input ``[eta, eta_dot, D^{alpha-1} eta, D^{alpha} eta]``, so that no
    measured signal is differentiated more than once; docs/controllers.md).

    The fractional derivatives are GL sums (:mod:`nhmr_exp.model.fractional`):
    ``definition="ramped"`` (default) differentiates ``rho(t) eta(t)`` with a
    quintic fade-in over ``ramp_s``; ``"caputo"`` removes the Taylor polynomial
    ``eta(0) + eta_dot(0) t`` built from the measured initial errors (the
    ``eta_ddot(0)`` term of order alpha + 2 cannot be measured, so its mild
    ``t^{-alpha}`` start-up term remains); ``"gl"`` is the paper's plain GL.
    The last :data:`GL_BLOCK` lags are summed by the compiled law, the far
    history exactly by blocked FFT (:class:`~nhmr_exp.model.fractional.FarField`).
    With the integral surface, ``caputo`` removes ``eta(0)`` only (both orders are below 1), and
    ``"oustaloup"`` replaces the GL sums by Oustaloup's band-limited approximations of
    ``s^{alpha-1}`` and ``s^alpha`` (:mod:`nhmr_exp.model.oustaloup`; band and order in
    ``oustaloup = {w_b, w_h, order}``), which the paper surface's orders above 1 cannot use.
    """

    n_in = 8
    input_families: tuple[str, ...] = ("eta", "eta_dot", "frac1", "frac2")
    _far: FarField | None

    def _init_fractional(
        self,
        alpha: float,
        definition: str,
        memory_s: float | None,
        ramp_s: float = 0.5,
        *,
        surface: str = "paper",
        lam2=(1.0, 1.0),
        oustaloup: Mapping[str, Any] | None = None,
    ) -> None:
        self.ramp_s = float(ramp_s)
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0):
            raise ValueError(f"controller.ramp_s={ramp_s!r}: must be > 0 [s]")
        alpha = float(alpha)
        if not (0.0 < alpha < 1.0):
            raise ValueError(f"controller.alpha={alpha!r}: must lie in the open interval (0, 1)")
        if surface not in SURFACES:
            raise ValueError(f"controller.surface={surface!r}: must be one of {', '.join(SURFACES)}")
        if definition not in DEFINITIONS:
            raise ValueError(f"controller.definition={definition!r}: must be one of {', '.join(DEFINITIONS)}")
        if definition == "oustaloup" and surface == "paper":
            raise ValueError(
                "controller.definition='oustaloup': needs controller.surface=integral (Oustaloup approximates "
                f"s^gamma for gamma in (-1, 1); the paper surface's orders {alpha + 1:g}, {alpha + 2:g} are not)"
            )
        if memory_s is not None and not (math.isfinite(memory_s) and memory_s > 0):
            raise ValueError(f"controller.memory_s={memory_s!r}: must be > 0 or null (full memory)")
        if memory_s is not None and definition == "oustaloup":
            raise ValueError(f"controller.memory_s={memory_s!r}: the Oustaloup operator has no memory window (null)")
        self.alpha = alpha
        self.definition = definition
        self.memory_s = memory_s
        self.surface = surface
        self.lam2 = _vec2("controller.lam2", lam2)
        ou = dict(oustaloup or {})
        known = {"w_b", "w_h", "order"}
        if set(ou) - known:
            raise ValueError(
                f"controller.oustaloup: unknown key(s) {sorted(set(ou) - known)}; allowed: {', '.join(sorted(known))}"
            )
        self.oustaloup = {"w_b": ou.get("w_b", 0.01), "w_h": ou.get("w_h", 100.0), "order": ou.get("order", 5)}
        if definition == "oustaloup":  # the band and order checked now; the period is known at reset
            from nhmr_exp.model.oustaloup import zpk

            for gamma in self.orders:
                zpk(gamma, self.oustaloup["w_b"], self.oustaloup["w_h"], self.oustaloup["order"])

    @property
    def orders(self) -> tuple[float, float]:
        """The orders of the two fractional signals (frac1, frac2) the network reads."""
        if self.surface == "paper":
            return self.alpha + 1.0, self.alpha + 2.0
        return self.alpha - 1.0, self.alpha

    def _check_surface(self, *, dt: float, duration: float) -> None:
        mem = self.memory_s
        if mem is not None:
            if mem > duration * (1.0 + 1e-9):
                raise ValueError(f"controller.memory_s={mem!r}: longer than the run (sim.duration={duration:g} s)")
            if mem < dt:
                raise ValueError(f"controller.memory_s={mem!r}: shorter than one step (sim.dt={dt:g} s)")

    def _surface_law(self, dt: float, n_steps: int) -> dict:
        from nhmr_exp.model.fractional import FarField, gl_weights, smooth_ramp

        code = SURFACES[self.surface]
        o1, o2 = self.orders
        if self.definition == "oustaloup":
            from nhmr_exp.model.oustaloup import design

            ou = self.oustaloup
            f1, f2 = (design(gamma=g, w_b=ou["w_b"], w_h=ou["w_h"], order=ou["order"], dt=dt) for g in (o1, o2))
            sos = np.stack([f1.sos, f2.sos])  # the same order N: the same number of sections
            self._far = None
            return dict(
                fractional=code,
                definition=DEFINITION_CODES["oustaloup"],
                lam2=self.lam2,
                ou_sos=sos,
                ou_st=np.zeros((2, 2, sos.shape[1], 2)),
            )
        n_rec = n_steps
        window = n_rec if self.memory_s is None else min(int(round(self.memory_s / dt)) + 1, n_rec)
        w1 = gl_weights(o1, window)
        w2 = gl_weights(o2, window)
        far = FarField(np.stack([w1, w2]), n_max=n_rec, width=2, block=GL_BLOCK)
        self._far = far
        B = min(GL_BLOCK, window)
        definition = DEFINITION_CODES[self.definition]
        ramp = smooth_ramp(np.arange(n_rec) * dt, self.ramp_s) if definition == 2 else np.ones(1)
        return dict(
            fractional=code,
            lam2=self.lam2,
            definition=definition,
            ramp=ramp,
            hist=np.zeros((n_rec, 2)),
            wn1=w1[:B].copy(),
            wn2=w2[:B].copy(),
            acc1=far.acc[0],
            acc2=far.acc[1],
            scale1=dt ** (-o1),
            scale2=dt ** (-o2),
        )
