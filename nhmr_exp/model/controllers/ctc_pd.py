"""Baseline (ours): computed torque with the nominal model plus PD on eta.

With the reduced model (6), ``M_bar nu_dot + V_bar nu + F_bar + tau_bar_d = P^T B tau``,
the law is::

    tau_bar = M_bar_n(theta) (v_d_ddot + Kd eta_dot + Kp eta) + V_bar_n(theta, nu) nu + F_bar_n(theta, nu)

where ``_n`` marks the *nominal* model: the configured robot without the
plant/nominal mismatch factors and without the payload changes
(:attr:`nhmr_exp.model.robot.Robot.nominal`), evaluated at the measured
heading and reduced velocity.  With an exact model and no disturbance the
error obeys ``eta_ddot + Kd eta_dot + Kp eta = 0``.  The disturbance T_d is
not compensated.  Kp and Kd are new gains (``gains.ctc``, ours); it shares
lam only for the logged ``S = eta_dot + lam eta`` (for comparison, unused by the law).
"""

from __future__ import annotations

import numpy as np

from nhmr_exp.model.controllers.base import CompiledController, _vec2, make_law
from nhmr_exp.model.controllers.law import CTC_PD, Law


class CTCPD(CompiledController):
    """Computed-torque controller with the nominal model and PD on eta.

    Parameters
    ----------
    kp : float or 2 floats
        Kp = diag > 0 [1/s^2].
    kd : float or 2 floats
        Kd = diag > 0 [1/s].
    lam : float or 2 floats
        lambda > 0 of the logged ``S = eta_dot + lam eta`` [1/s] (not used by the law).
    """

    uses_model = True

    def __init__(self, *, kp=(25.0, 25.0), kd=(10.0, 10.0), lam=(2.0, 2.0)) -> None:
        self.kp = _vec2("controller.kp", kp)
        self.kd = _vec2("controller.kd", kd)
        self.lam = _vec2("controller.lam", lam)
        self.log: dict[str, np.ndarray] = {}

    def _make_law(self, dt: float, n_steps: int, robot) -> Law:
        if robot is None:
            raise ValueError("CTCPD.reset needs robot= (its nominal model)")
        p = robot.nominal
        model = np.array(
            [
                p.m,
                p.inertia,
                p.h,
                p.r,
                p.b,
                p.friction_viscous,
                p.friction_coulomb,
                p.friction_eps,
                1.0 if robot.reduction == "y_theta" else 0.0,
            ]
        )
        return make_law(self.log, dt=dt, kind=CTC_PD, kp=self.kp, kd=self.kd, lam=self.lam, model=model)
