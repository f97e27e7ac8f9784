"""A second, independent plant: MuJoCo, two driven wheels on a floor with friction.

The MJCF model is generated from the robot config (:func:`mjcf`); nothing enforces the
nonholonomic constraint (2): the wheels roll because the floor's Coulomb friction holds them,
and they slip when it cannot.  Physics is stepped by ``mujoco.mj_step`` (public Python API
only: ``MjModel.from_xml_string``, ``MjData``, ``mj_step``, ``mj_forward``, ``ctrl``,
``qfrc_applied``, ``xfrc_applied``, ``warning``).

Model (``plant=mujoco``, ``conf/plant/mujoco.yaml``; docs/plants.md)

* **chassis**: a free body whose frame sits at the axle midpoint, at the axle height ``r``;
  mass ``m - 2 m_w`` (the robot's ``m`` is the total, ``m_w`` = ``plant.wheel_mass``) with its
  CoM on the body's x axis behind the axle, placed so that the *total* CoM is ``h`` behind the
  axle midpoint, as in :mod:`nhmr_exp.model.robot`; its yaw inertia about its own CoM is chosen
  so that the total yaw inertia about the axle midpoint is the robot's ``I`` (which is about the
  axle midpoint, eq. 1): ``I_c = I - m_c x_c^2 - 2 (m_w b^2 + I_w,yaw)``.
* **wheels**: two bodies on hinges about the body's y axis at ``y = -b`` (right) and ``+b``
  (left), a positive hinge angle rolling forward; contact geometry a sphere of radius ``r``
  (a point contact, no cylinder edges); mass ``m_w`` with the inertia of a thin disc
  (``m_w r^2 / 2`` about the axle, ``m_w r^2 / 4`` about the others).
* **caster**: a frictionless sphere (radius ``r / 2``, contact priority over the floor,
  ``condim=1``) on the chassis, ``plant.caster_offset`` behind the axle; it carries part of the
  weight and no tangential force.
* **floor**: a plane with sliding friction ``plant.friction`` (the wheels' geoms carry the same
  value; MuJoCo takes the larger); elliptic friction cones, ``impratio`` = ``plant.impratio``.
* **inputs**: the wheel torques drive motor actuators on the hinges (gear 1); the robot's wheel
  friction (``friction_viscous``, ``friction_coulomb`` with its tanh smoothing) acts on the
  hinges through ``qfrc_applied``, from the hinge speeds; the disturbance ``T_d`` of eq. (1),
  which enters on the left-hand side, pushes the chassis with the world-frame force
  ``-(F_x, F_y)`` at the axle midpoint and the yaw torque ``-tau_theta`` (``xfrc_applied``, the
  force moved to the chassis CoM with its moment).
* **timestep** ``sim.dt`` (one ``mj_step`` per plant step), integrator ``plant.integrator``
  (default MuJoCo's semi-implicit Euler).

State map (the loop's ``z = [x, y, theta, s, nu1, nu2]``): ``x, y`` the chassis frame origin;
``theta`` its yaw, unwrapped (continuous); ``s`` the trapezoidal integral of the forward speed
``u = v . (cos theta, sin theta)``; ``nu2 = dtheta/dt`` (world z rate); ``nu1 = dy/dt``
(``y_theta``) or ``u`` (``v_omega``).  The encoders read the hinge angles (:meth:`sensed`).
Slip signals: ``slip_lat`` = the body-frame lateral velocity of the axle midpoint
``v_y = -v_x sin theta + v_y cos theta`` (the left side of constraint 2) and
``slip_right, slip_left`` = the longitudinal slip speed of each wheel,
``u +- b theta_dot - r phi_dot`` [m/s].
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from nhmr_exp.model.controllers.law import JitOptions, njit
from nhmr_exp.model.plants.base import Plant, PlantDiverged

#: MuJoCo's mjMAXVAL: larger control inputs, positions, velocities or accelerations are "unstable"
MJ_MAXVAL = 1e10
#: steps between two looks at MuJoCo's warning counters (the checks that cost nothing run every step)
WARN_CHECK = 100

#: MuJoCo's integrators (``<option integrator=...>``)
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")

#: the extra that installs MuJoCo
EXTRA_HINT = "pip install 'nhmr-exp[mujoco]'"

_JIT = JitOptions(cache=True, nogil=True, fastmath=False, error_model="numpy")

# layout of the per-run auxiliary array ``aux`` (the loop's bookkeeping beside MjData)
_A_TH = 0  # unwrapped heading theta [rad]
_A_S = 1  # arc length s [m]
_A_U = 2  # forward speed u at the last sample [m/s]
_A_PHI0 = 3  # hinge angles at t = 0 (right, left) [rad]
_A_TH0 = 5  # heading at t = 0 [rad]
_A_S0 = 6  # arc length at t = 0 [m]
_A_SLIP = 7  # slip_lat, slip_right, slip_left [m/s]
_A_SIZE = 10


def import_mujoco():
    """The ``mujoco`` module, or ``ValueError`` naming the extra to install.

    MuJoCo's warnings go to this project's log (``nhmr_exp``, WARNING) instead of its default
    ``MUJOCO_LOG.TXT`` in the working folder, unless the process already set a handler
    (``mujoco.set_mju_user_warning``); the run itself stops on them (:meth:`MujocoPlant.step`)."""
    try:
        import mujoco
    except ImportError:
        raise ValueError(f"plant=mujoco needs the mujoco package: {EXTRA_HINT}") from None
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_warning)
    return mujoco


def _log_warning(text: str) -> None:
    logging.getLogger("nhmr_exp").warning("MuJoCo: %s", str(text).strip())


def _positive(key: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{key}={value!r}: must be a finite number > 0")
    return v


def mass_properties(p, wheel_mass: float) -> dict[str, float]:
    """Chassis mass, CoM offset and yaw inertia that give the robot's totals (module docstring).

    Returns ``m_c`` [kg], ``x_c`` [m] (chassis CoM on the body x axis, negative = behind the
    axle), ``izz_c`` [kg m^2] (chassis yaw inertia about its CoM), ``i_spin``, ``i_side``
    [kg m^2] (wheel inertia about its axle and the other two axes).  Raises ``ValueError`` when
    the robot's ``m``, ``I``, ``h`` leave no positive chassis mass or inertia."""
    m_c = p.m - 2.0 * wheel_mass
    if not m_c > 0:
        raise ValueError(f"plant.wheel_mass={wheel_mass!r}: two wheels must weigh less than robot.m={p.m!r} [kg]")
    x_c = -p.h * p.m / m_c  # total CoM (m_c x_c + 2 m_w 0) / m = -h
    i_spin = 0.5 * wheel_mass * p.r**2
    i_side = 0.25 * wheel_mass * p.r**2
    izz_c = p.inertia - m_c * x_c**2 - 2.0 * (wheel_mass * p.b**2 + i_side)
    if not izz_c > 0:
        raise ValueError(
            f"robot.inertia={p.inertia!r}: too small for m={p.m!r} kg, h={p.h!r} m, b={p.b!r} m and "
            f"plant.wheel_mass={wheel_mass!r} kg (the chassis would need a yaw inertia {izz_c:.3g} <= 0 about its CoM)"
        )
    return {"m_c": m_c, "x_c": x_c, "izz_c": izz_c, "i_spin": i_spin, "i_side": i_side}


def mjcf(
    p,
    *,
    dt: float,
    friction: float,
    wheel_mass: float,
    caster_offset: float,
    impratio: float,
    integrator: str = "Euler",
) -> str:
    """The MJCF text of the robot ``p`` (:class:`~nhmr_exp.model.robot.RobotParams`) on a floor
    with sliding friction ``friction`` and timestep ``dt`` [s] (module docstring)."""
    mp = mass_properties(p, wheel_mass)
    r, b = p.r, p.b
    izz = mp["izz_c"]
    ixy = 0.6 * izz  # roll and pitch inertia of a flat body (ours; they barely matter on a floor)
    rc = 0.5 * r
    wheels = []
    for name, side in (("right", -1.0), ("left", 1.0)):
        wheels.append(
            f"""
      <body name="wheel_{name}" pos="0 {side * b!r} 0">
        <joint name="{name}" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{wheel_mass!r}" diaginertia="{mp["i_side"]!r} {mp["i_spin"]!r} {mp["i_side"]!r}"/>
        <geom name="wheel_{name}" type="sphere" size="{r!r}" friction="{friction!r} 0 0" condim="3"/>
      </body>"""
        )
    return f"""<mujoco model="nhmr_differential_drive">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{dt!r}" integrator="{integrator}" cone="elliptic" impratio="{impratio!r}" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="{friction!r} 0 0" condim="3"/>
    <body name="chassis" pos="0 0 {r!r}">
      <freejoint name="chassis"/>
      <inertial pos="{mp["x_c"]!r} 0 0" mass="{mp["m_c"]!r}" diaginertia="{ixy!r} {ixy!r} {izz!r}"/>
      <geom name="body" type="box" size="{0.5 * b!r} {0.8 * b!r} {0.5 * r!r}" contype="0" conaffinity="0"/>
      <geom name="caster" type="sphere" size="{rc!r}" pos="{-caster_offset!r} 0 {rc - r!r}"
            friction="0 0 0" condim="1" priority="1"/>{"".join(wheels)}
    </body>
  </worldbody>
  <actuator>
    <motor name="right" joint="right" gear="1"/>
    <motor name="left" joint="left" gear="1"/>
  </actuator>
</mujoco>
"""


@njit(**_JIT)
def _inputs(tau_r, tau_l, td, qpos, qvel, c, ctrl, qfrc, xfrc):
    """Set the actuator inputs, the wheel friction (on the hinges) and the disturbance (on the
    chassis: -(F_x, F_y) at the axle midpoint, moved to the chassis CoM, and -tau_theta).
    ``c``: the constants ``[x_c, r, b, f_v, f_c, eps]``."""
    x_c, fv, fc, eps = c[0], c[3], c[4], c[5]
    fx, fy, ft = td[0], td[1], td[2]
    ctrl[0] = tau_r
    ctrl[1] = tau_l
    wr = qvel[6]
    wl = qvel[7]
    qfrc[6] = -(fv * wr + fc * math.tanh(wr / eps))
    qfrc[7] = -(fv * wl + fc * math.tanh(wl / eps))
    qw, qx, qy, qz = qpos[3], qpos[4], qpos[5], qpos[6]
    # chassis CoM offset from the axle midpoint in the world frame: R (x_c, 0, 0)
    cx = x_c * (1.0 - 2.0 * (qy * qy + qz * qz))
    cy = x_c * 2.0 * (qx * qy + qw * qz)
    cz = x_c * 2.0 * (qx * qz - qw * qy)
    gx, gy = -fx, -fy
    # moment about the CoM of the force at the axle midpoint: (p_axle - p_com) x F = -c x F
    xfrc[1, 0] = gx
    xfrc[1, 1] = gy
    xfrc[1, 2] = 0.0
    xfrc[1, 3] = cz * gy
    xfrc[1, 4] = -cz * gx
    xfrc[1, 5] = -(cx * gy - cy * gx) - ft


@njit(**_JIT)
def _observe(qpos, qvel, aux, z, c, dt, ytheta, first):
    """The loop's state vector ``z`` from MjData's ``qpos, qvel`` (module docstring); updates the
    unwrapped heading, the arc length and the slip speeds in ``aux``.  Returns False if the
    state is not finite.  ``c``: the constants of :func:`_inputs`."""
    r_, b_ = c[1], c[2]
    qw, qx, qy, qz = qpos[3], qpos[4], qpos[5], qpos[6]
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    if first:
        th = yaw
    else:
        d = yaw - aux[_A_TH]
        th = aux[_A_TH] + math.atan2(math.sin(d), math.cos(d))
    c, s = math.cos(th), math.sin(th)
    vx, vy = qvel[0], qvel[1]
    wx, wy, wz = qvel[3], qvel[4], qvel[5]  # body-frame angular velocity
    # world z component of R omega
    thd = 2.0 * (qx * qz - qw * qy) * wx + 2.0 * (qy * qz + qw * qx) * wy + (1.0 - 2.0 * (qx * qx + qy * qy)) * wz
    u = vx * c + vy * s
    if first:
        arc = aux[_A_S]
    else:
        arc = aux[_A_S] + 0.5 * dt * (aux[_A_U] + u)
    aux[_A_TH] = th
    aux[_A_S] = arc
    aux[_A_U] = u
    aux[_A_SLIP] = -vx * s + vy * c
    aux[_A_SLIP + 1] = u + b_ * thd - r_ * qvel[6]
    aux[_A_SLIP + 2] = u - b_ * thd - r_ * qvel[7]
    z[0] = qpos[0]
    z[1] = qpos[1]
    z[2] = th
    z[3] = arc
    z[4] = vy if ytheta else u
    z[5] = thd
    for i in range(6):
        if not math.isfinite(z[i]):
            return False
    return True


@dataclass
class MujocoState:
    """A run's state: MuJoCo's ``MjData`` (the physics state), numpy views of its arrays, the
    models of the parameter schedule, and the loop's bookkeeping ``aux`` and ``z``."""

    data: Any
    models: list
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc: np.ndarray
    xfrc: np.ndarray
    aux: np.ndarray
    z: np.ndarray
    zs: np.ndarray
    consts: np.ndarray
    encoders: bool
    dt: float
    ytheta: bool


class MujocoPlant(Plant):
    """The robot as a MuJoCo model: wheels on a floor with Coulomb friction (module docstring).

    Parameters
    ----------
    friction : float
        Sliding friction coefficient of the wheel-floor contacts (> 0, default 1.0).
    wheel_mass : float
        Mass of each wheel [kg] (> 0, part of the robot's total ``m``; default 0.1).
    caster_offset : float
        Distance of the caster behind the axle midpoint [m] (> robot.h, so that the CoM lies
        between the axle and the caster; default 0.4).
    impratio : float
        MuJoCo's ratio of frictional to normal constraint impedance (>= 1, default 10: stiffer
        friction, less creep of the soft contacts).
    settle_s : float
        Time [s] the robot is left to settle on its contacts before a run (:func:`rest_pose`;
        > 0, default 0.5).
    integrator : {"Euler", "RK4", "implicit", "implicitfast"}
        MuJoCo's integrator (default ``Euler``, MuJoCo's own default: semi-implicit Euler, whose
        position lags the exact solution of a held torque by about half a step; ``RK4`` as the
        Euler-Lagrange plant, docs/plants.md).
    """

    name = "mujoco"
    signals = ("slip_lat", "slip_right", "slip_left")

    def __init__(
        self,
        *,
        friction: float = 1.0,
        wheel_mass: float = 0.1,
        caster_offset: float = 0.4,
        impratio: float = 10.0,
        settle_s: float = 0.5,
        integrator: str = "Euler",
    ) -> None:
        self.settle_s = _positive("plant.settle_s", settle_s)
        if integrator not in INTEGRATORS:
            raise ValueError(f"plant.integrator={integrator!r}: must be one of {', '.join(INTEGRATORS)}")
        self.integrator = integrator
        self.friction = _positive("plant.friction", friction)
        self.wheel_mass = _positive("plant.wheel_mass", wheel_mass)
        self.caster_offset = _positive("plant.caster_offset", caster_offset)
        self.impratio = _positive("plant.impratio", impratio)
        if self.impratio < 1:
            raise ValueError(f"plant.impratio={impratio!r}: must be >= 1")
        import_mujoco()  # fail at build time, with the extra to install

    def settings(self) -> dict[str, float]:
        return {"friction": self.friction}

    def why_not_compiled(self) -> str | None:
        return "the MuJoCo plant is stepped by mujoco.mj_step, outside the compiled kernel"

    def _models(self, robot, sim) -> tuple[list, np.ndarray]:
        mujoco = import_mujoco()
        for key in ("r", "b"):
            _positive(f"robot.{key}", getattr(robot.params, key))
        t = np.arange(sim.n_steps + 1) * sim.dt
        sets, idx = robot.schedule(t)
        models = []
        for p in sets:
            if not self.caster_offset > p.h:
                raise ValueError(
                    f"plant.caster_offset={self.caster_offset!r}: must exceed robot.h={p.h!r} [m] "
                    "(the CoM must lie between the axle and the caster)"
                )
            text = mjcf(
                p,
                dt=sim.dt,
                friction=self.friction,
                wheel_mass=self.wheel_mass,
                caster_offset=self.caster_offset,
                impratio=self.impratio,
                integrator=self.integrator,
            )
            try:
                models.append(mujoco.MjModel.from_xml_string(text))
            except Exception as exc:  # MuJoCo's own message (ValueError for XML and compile errors)
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                raise ValueError(f"plant: MuJoCo rejected the MJCF built from the robot config: {first}") from None
        return models, idx

    def check(self, *, robot, sim) -> None:
        self._models(robot, sim)

    def start(self, *, robot, sim, z0, encoders):
        mujoco = import_mujoco()
        models, idx = self._models(robot, sim)
        m0 = models[0]
        data = mujoco.MjData(m0)
        p = robot.params
        ytheta = robot.reduction == "y_theta"
        x, y, th, s, n1, n2 = (float(v) for v in z0)
        zr, (qw, qx, qy, qz) = rest_pose(mujoco, m0, self.settle_s)
        cw, sw = math.cos(0.5 * th), math.sin(0.5 * th)  # the heading: q_yaw(theta) * q_rest
        data.qpos[:3] = x, y, zr
        data.qpos[3:7] = cw * qw - sw * qz, cw * qx - sw * qy, cw * qy + sw * qx, cw * qz + sw * qw
        u = n1 / math.sin(th) if ytheta else n1
        data.qvel[:6] = u * math.cos(th), u * math.sin(th), 0.0, 0.0, 0.0, n2
        data.qvel[6] = (u + p.b * n2) / p.r
        data.qvel[7] = (u - p.b * n2) / p.r
        mujoco.mj_forward(m0, data)
        aux = np.zeros(_A_SIZE)
        aux[_A_S] = s
        aux[_A_S0] = s
        aux[_A_TH0] = th
        aux[_A_PHI0], aux[_A_PHI0 + 1] = data.qpos[7], data.qpos[8]
        mp = mass_properties(p, self.wheel_mass)
        state = MujocoState(
            data=data,
            models=[models[i] for i in idx.tolist()],  # the model in force at each plant step
            qpos=data.qpos,
            qvel=data.qvel,
            ctrl=data.ctrl,
            qfrc=data.qfrc_applied,
            xfrc=data.xfrc_applied,
            aux=aux,
            z=np.zeros(6),
            zs=np.zeros(6),
            consts=np.array([mp["x_c"], p.r, p.b, p.friction_viscous, p.friction_coulomb, p.friction_eps]),
            encoders=bool(encoders),
            dt=float(sim.dt),
            ytheta=ytheta,
        )
        _observe(state.qpos, state.qvel, aux, state.z, state.consts, state.dt, ytheta, True)
        return state

    def step(self, state, k, tau_r, tau_l, td):
        """One ``mj_step``; the returned vector is ``state.z`` (valid until the next step).

        MuJoCo's instability warnings stop the run (:class:`PlantDiverged`): a control input
        beyond ``mjMAXVAL`` (which MuJoCo would zero with ``mjWARN_BADCTRL``) is refused here; a
        bad position, velocity or acceleration makes MuJoCo reset the data (its time jumps back),
        seen after every step; any other warning is looked for every :data:`WARN_CHECK` steps."""
        qpos, qvel, c, data, dt = state.qpos, state.qvel, state.consts, state.data, state.dt
        if not (abs(tau_r) < MJ_MAXVAL and abs(tau_l) < MJ_MAXVAL):
            raise PlantDiverged(
                f"MuJoCo refuses wheel torques ({tau_r:.3g}, {tau_l:.3g}) N m beyond mjMAXVAL={MJ_MAXVAL:g} "
                "(mjWARN_BADCTRL: the simulation is unstable)"
            )
        _inputs(tau_r, tau_l, td, qpos, qvel, c, state.ctrl, state.qfrc, state.xfrc)
        t_expected = data.time + dt
        _MJ_STEP(state.models[k], data)
        if abs(data.time - t_expected) > 0.5 * dt:  # MuJoCo reset the data: it found the state unstable
            raise PlantDiverged(f"MuJoCo flagged the simulation unstable ({warnings_text(data) or 'data reset'})")
        if not _observe(qpos, qvel, state.aux, state.z, c, dt, state.ytheta, False):
            raise PlantDiverged("non-finite MuJoCo state")
        if k % WARN_CHECK == 0:
            text = warnings_text(data)
            if text:
                raise PlantDiverged(f"MuJoCo flagged the simulation unstable ({text})")
        return state.z

    def sensed(self, state):
        if not state.encoders:
            return state.z
        # the pose the encoders see: (s, theta) from the hinge angles (hardware.measure turns them
        # back into the same wheel angles); a wheel past its traction limit turns its hinge
        # without moving the chassis, and the encoders then report the wheel (docs/plants.md)
        r_, b_ = state.consts[1], state.consts[2]
        a = state.aux
        dr = state.qpos[7] - a[_A_PHI0]
        dl = state.qpos[8] - a[_A_PHI0 + 1]
        zs = state.zs
        zs[:] = state.z
        zs[2] = a[_A_TH0] + 0.5 * r_ * (dr - dl) / b_
        zs[3] = a[_A_S0] + 0.5 * r_ * (dr + dl)
        return zs

    def record(self, state, sig, k):
        a = state.aux
        sig["slip_lat"][k] = a[_A_SLIP]
        sig["slip_right"][k] = a[_A_SLIP + 1]
        sig["slip_left"][k] = a[_A_SLIP + 2]


def rest_pose(mujoco, model, settle_s: float) -> tuple[float, tuple[float, float, float, float]]:
    """Height [m] and orientation (unit quaternion w, x, y, z) of the chassis frame at rest on the
    floor: the robot dropped from axle height ``r`` at the origin with heading 0 and left for
    ``settle_s`` seconds without torques (a separate ``MjData``).  A run starts from this pose,
    moved and turned to its initial state, so that the soft contacts already carry the weight:
    started at the nominal height, the wheels would spin free under the first torques."""
    d = mujoco.MjData(model)
    d.qpos[2] = model.body_pos[model.body("chassis").id][2]
    for _ in range(max(1, int(round(settle_s / model.opt.timestep)))):
        mujoco.mj_step(model, d)
    q = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
    return float(d.qpos[2]), (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def warnings_text(data) -> str:
    """The MuJoCo warnings raised so far in ``data`` (``name x count``), "" if none."""
    import mujoco

    out = []
    for name, w in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        n = int(data.warning[int(w)].number)
        if n:
            out.append(f"{name} x{n}")
    return ", ".join(out)


def _mj_step(model, data):  # replaced by mujoco.mj_step on first import (below)
    import mujoco

    mujoco.mj_step(model, data)


try:
    import mujoco as _mujoco

    _MJ_STEP = _mujoco.mj_step
except ImportError:  # the extra is not installed: MujocoPlant() says which one to install
    _MJ_STEP = _mj_step
