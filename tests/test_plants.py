"""Tests of the plant interface (nhmr_exp.model.plants): the Euler-Lagrange plant behind the loop,
and the MuJoCo plant against closed forms, the Euler-Lagrange plant and bad input."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from nhmr_exp.model import robot as rb
from nhmr_exp.model.controllers import CTCPD, SMCRBF
from nhmr_exp.model.disturbances import MeasurementNoise, Sinusoid, Step, Sum
from nhmr_exp.model.metrics import compute_metrics
from nhmr_exp.model.plants import LagrangePlant
from nhmr_exp.model.signals import SIGNALS
from nhmr_exp.model.simulate import InitialCondition, SimSettings, resolve_engine, simulate
from nhmr_exp.model.trajectories import SinusoidYTheta

mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra (make setup installs it)")

from nhmr_exp.model.plants import mujoco_floor as mf  # noqa: E402
from nhmr_exp.model.plants.mujoco_floor import MujocoPlant  # noqa: E402

DT = 1e-3
#: conf/trajectory/sinusoid.yaml (its 0.2 rad/s; the class default 0.5 rad/s asks a wheel for more
#: traction at the start than the floor's friction gives at mu = 1: the wheels spin, docs/plants.md)
PAPER_REFERENCE = SinusoidYTheta(w_y=0.2, w_theta=0.2)


def _sim(duration=1.0, **kw):
    return SimSettings(dt=DT, duration=duration, **kw)


def _open_loop(plant, robot, z0, tau, td, n, *, encoders=False):
    """Step ``plant`` n times with constant wheel torques and disturbance; the state vectors."""
    sim = _sim(n * DT)
    state = plant.start(robot=robot, sim=sim, z0=np.asarray(z0, dtype=float), encoders=encoders)
    zs = [np.array(plant.sensed(state))]
    for k in range(n):
        zs.append(np.array(plant.step(state, k, tau[0], tau[1], np.asarray(td, dtype=float))))
    return np.array(zs), state


# ---------------------------------------------------------------------------------------------
# the MJCF: the robot's totals, closed forms
# ---------------------------------------------------------------------------------------------


def test_mjcf_has_the_robots_mass_com_and_yaw_inertia_about_the_axle():
    robot = rb.make_robot(
        m=10.0, inertia=5.0, h=0.1, b=0.5, r=0.05, changes=[{"time": 10.0, "m": 12.0, "inertia": 6.0}]
    )
    plant = MujocoPlant(wheel_mass=0.2)
    models, idx = plant._models(robot, _sim(20.0))
    assert len(models) == 2 and idx[0] == 0 and idx[-1] == 1  # one model per parameter set
    for model, p in zip(models, (robot.params_at(0.0), robot.params_at(10.0))):
        ids = [model.body(n).id for n in ("chassis", "wheel_right", "wheel_left")]
        mass = model.body_mass[ids]
        assert mass.sum() == pytest.approx(p.m, rel=1e-12)
        # positions in the chassis frame (origin: the axle midpoint); wheels at y = -b, +b
        pos = np.array([model.body_ipos[ids[0]], model.body_pos[ids[1]], model.body_pos[ids[2]]])
        np.testing.assert_allclose(pos[1:, 1], [-p.b, p.b])
        com = (mass[:, None] * pos).sum(axis=0) / mass.sum()
        assert com[0] == pytest.approx(-p.h, rel=1e-12) and abs(com[1]) < 1e-15  # CoM h behind the axle
        izz = sum(model.body_inertia[i][2] + m * (q[0] ** 2 + q[1] ** 2) for i, m, q in zip(ids, mass, pos))
        assert izz == pytest.approx(p.inertia, rel=1e-12)  # I about the axle midpoint (eq. 1)
        # the wheels: thin discs, m_w r^2 / 2 about the axle
        assert model.body_inertia[ids[1]][1] == pytest.approx(0.5 * 0.2 * p.r**2)
        assert model.opt.timestep == DT


# ---------------------------------------------------------------------------------------------
# open loop: closed forms and the sign conventions of the Euler-Lagrange plant
# ---------------------------------------------------------------------------------------------


def _frictionless_robot(**kw):
    return rb.make_robot(reduction="v_omega", friction_viscous=0.0, friction_coulomb=0.0, changes=[], **kw)


def test_at_rest_without_torque_the_robot_stays_put():
    robot = _frictionless_robot()
    z, state = _open_loop(MujocoPlant(), robot, [0.3, -0.2, 0.7, 0.0, 0.0, 0.0], (0.0, 0.0), (0.0, 0.0, 0.0), 1000)
    np.testing.assert_allclose(z[-1], z[0], atol=1e-7)
    assert np.max(np.abs(state.aux[mf._A_SLIP : mf._A_SLIP + 3])) < 1e-6


def test_equal_torques_accelerate_along_the_heading_with_the_wheels_inertia():
    """u_dot = 2 tau / (r m_eff), m_eff = m + 2 I_spin / r^2 (the Euler-Lagrange plant: m)."""
    robot, tau, m_w = _frictionless_robot(), 0.2, 0.1
    p = robot.params
    th0 = 0.4
    z, _ = _open_loop(MujocoPlant(wheel_mass=m_w), robot, [0, 0, th0, 0, 0, 0], (tau, tau), (0, 0, 0), 500)
    z_l, _ = _open_loop(LagrangePlant(), robot, [0, 0, th0, 0, 0, 0], (tau, tau), (0, 0, 0), 500)
    t = 0.5
    m_eff = p.m + 2 * (0.5 * m_w * p.r**2) / p.r**2
    # the soft contact sinks ~0.1 mm: the rolling radius is that much smaller than r (docs/plants.md)
    assert z[-1, 4] == pytest.approx(2 * tau / (p.r * m_eff) * t, rel=4e-3)  # u
    assert z_l[-1, 4] == pytest.approx(2 * tau / (p.r * p.m) * t, rel=1e-9)
    assert z[-1, 3] == pytest.approx(tau / (p.r * m_eff) * t**2, rel=6e-3)  # s = a t^2 / 2
    assert math.atan2(z[-1, 1], z[-1, 0]) == pytest.approx(th0, abs=1e-4)  # along the heading
    assert abs(z[-1, 2] - th0) < 1e-5 and abs(z[-1, 5]) < 1e-4


def test_disturbance_enters_as_in_eq1_force_and_yaw_torque():
    """T_d is on the left-hand side of eq. (1): a force F_x along the heading decelerates, a
    torque tau_theta turns clockwise; both plants agree on the signs and, early on, the rates."""
    robot = _frictionless_robot()
    p = robot.params
    for td, col, ratio in (((3.0, 0.0, 0.0), 4, p.m), ((0.0, 0.0, 1.5), 5, p.inertia)):
        z, _ = _open_loop(MujocoPlant(), robot, [0, 0, 0.0, 0, 0, 0], (0.0, 0.0), td, 200)
        z_l, _ = _open_loop(LagrangePlant(), robot, [0, 0, 0.0, 0, 0, 0], (0.0, 0.0), td, 200)
        expected = -max(td) / ratio * 0.2
        assert z_l[-1, col] == pytest.approx(expected, rel=2e-2)
        assert z[-1, col] == pytest.approx(z_l[-1, col], rel=2e-2)  # the wheels' inertia: ~1 %


def test_encoders_read_the_hinge_angles():
    robot = _frictionless_robot()
    z, state = _open_loop(MujocoPlant(), robot, [0, 0, 0.2, 0.1, 0, 0], (0.3, 0.1), (0, 0, 0), 300, encoders=True)
    zs = mf.MujocoPlant().sensed(state)
    dr, dl = state.qpos[7] - state.aux[mf._A_PHI0], state.qpos[8] - state.aux[mf._A_PHI0 + 1]
    # hardware.measure turns (s, theta) back into wheel angles ((s - s0) +- b (theta - theta0)) / r
    np.testing.assert_allclose(((zs[3] - 0.1) + p_b(robot) * (zs[2] - 0.2)) / robot.params.r, dr, rtol=1e-12)
    np.testing.assert_allclose(((zs[3] - 0.1) - p_b(robot) * (zs[2] - 0.2)) / robot.params.r, dl, rtol=1e-12)
    assert dr > dl > 0  # more torque on the right wheel: it turned further


def p_b(robot):
    return robot.params.b


def test_sensed_pose_follows_the_chassis_while_the_wheels_roll():
    """Within the traction limit the encoders' (theta, s) are the chassis' own, and the hinge
    rates are its (u, theta_dot): r (phi_R' + phi_L') / 2 = u, r (phi_R' - phi_L') / (2 b) =
    theta_dot (the wheel kinematics of hardware.measure).  A swapped wheel, a sign or an offset
    of the hinge angles, or an initial pose other than z0 would be off by far more than the
    soft contact's creep (0.3-0.5 % here)."""
    robot = rb.make_robot(reduction="v_omega", changes=[])  # with the robot's wheel friction
    p = robot.params
    z0 = [0.3, -0.2, 2.5, 0.1, 0.0, 0.0]
    plant = MujocoPlant()
    state = plant.start(robot=robot, sim=_sim(0.5), z0=np.asarray(z0, dtype=float), encoders=True)
    np.testing.assert_array_equal(plant.sensed(state), z0)  # the odometry starts at the true pose
    true, seen, rates = [], [], []
    for k in range(500):  # 0.4 and 0.1 N m: below mu N r = 1.84 N m, turning left
        true.append(np.array(plant.step(state, k, 0.4, 0.1, np.zeros(3))))
        seen.append(np.array(plant.sensed(state)))
        wr, wl = state.qvel[6], state.qvel[7]
        rates.append((p.r * (wr + wl) / 2, p.r * (wr - wl) / (2 * p.b)))
    true, seen, rates = np.array(true), np.array(seen), np.array(rates)
    np.testing.assert_array_equal(seen[:, [0, 1, 4, 5]], true[:, [0, 1, 4, 5]])  # only theta, s are read
    d_th, d_s = true[-1, 2] - z0[2], true[-1, 3] - z0[3]
    assert d_th > 0.05 and d_s > 0.05  # [rad], [m]: it moved and turned
    assert np.max(np.abs(seen[:, 2] - true[:, 2])) < 0.01 * d_th
    assert np.max(np.abs(seen[:, 3] - true[:, 3])) < 0.01 * d_s
    np.testing.assert_allclose(rates[100:], true[100:, 4:6], rtol=0.01)


def _cartesian_encoders(compose, plant, duration, *extra):
    """The Cartesian study's run (figure-eight, kinematic guidance, v_omega) of ctc_pd with
    1024-count encoders on ``plant``: the result and its metrics."""
    from nhmr_exp.experiment import build

    overrides = ["experiment=cartesian", "controller=ctc_pd", f"sim.duration={duration}"]
    exp = build(compose([*overrides, "measurement.encoder_cpr=1024", "log=off", f"plant={plant}", *extra]))
    res = exp.simulate()
    return res, compute_metrics(res, steady_state_from=exp.steady_state_from)


def test_encoder_odometry_on_the_figure_eight_agrees_with_lagrange_when_the_wheels_grip(compose):
    """With the traction the start asks for (mu = 1.5: mu N r = 2.8 N m against the 2.2 N m the
    left wheel gets), the encoders' odometry through the kinematic guidance runs on MuJoCo as on
    the Euler-Lagrange plant (docs/plants.md, "Encoders at the traction limit")."""
    a, ma = _cartesian_encoders(compose, "lagrange", 5)
    b, mb = _cartesian_encoders(compose, "mujoco", 5, "plant.friction=1.5")
    assert a.status == b.status == "completed", b.reason
    for key in ("l2.pos", "l2.eta1"):  # measured: +0.8 %, +1.4 %
        assert mb[key] == pytest.approx(ma[key], rel=0.05), key


def test_encoders_on_a_wheel_past_its_traction_limit_see_the_wheel_not_the_robot(compose):
    """At mu = 1 the figure-eight's start asks the left wheel for 2.14 N m, above the
    mu N r = 1.84 N m its contact transmits: that wheel spins while the chassis barely turns,
    so the encoders' heading leaves the chassis' and the loop, closed through the encoders
    around the bare wheel's spin inertia, stops as diverged (docs/plants.md)."""
    res, _ = _cartesian_encoders(compose, "mujoco", 0.3, "plant.friction=1.0")
    assert res.status == "diverged" and "sim.tau_max" in res.reason
    k = int(np.argmax(np.abs(res["slip_left"]) > 0.5))  # the left wheel breaks loose [m/s]
    assert 0 < k < 40 and np.max(np.abs(res["slip_right"][:k])) < 0.05  # within 40 ms; the right one grips
    assert abs(res["theta"][k] - res["theta"][0]) < 1e-3  # [rad]: the chassis has not turned


# ---------------------------------------------------------------------------------------------
# closed loop: the loop, the engine, agreement with the Euler-Lagrange plant, slip
# ---------------------------------------------------------------------------------------------


def _paper(plant=None, *, controller=None, duration=3.0, disturbance=None, **kw):
    return simulate(
        robot=rb.make_robot(),
        controller=controller or CTCPD(),
        trajectory=PAPER_REFERENCE,
        disturbance=disturbance,
        sim=_sim(duration, **kw),
        initial=InitialCondition(offset=(0.05, 0.05)),  # the config's start (conf/config.yaml)
        rng=np.random.default_rng(0),
        plant=plant,
    )


def test_lagrange_plant_is_the_default_bit_for_bit():
    a = _paper(engine="reference", controller=SMCRBF())
    b = _paper(LagrangePlant(), engine="reference", controller=SMCRBF())
    for name in SIGNALS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a.info["plant"] == "lagrange" and not np.any(a["slip_lat"])
    assert not any(k.startswith(("slip.", "plant.")) for k in compute_metrics(a))


def test_engine_selection_names_the_plant():
    assert resolve_engine(_sim(), CTCPD(), LagrangePlant()) == "fast"
    assert resolve_engine(_sim(), CTCPD(), MujocoPlant()) == "reference"
    with pytest.raises(ValueError, match=r"sim.engine='fast'.*mujoco plant.*mj_step"):
        resolve_engine(_sim(engine="fast"), CTCPD(), MujocoPlant())


def test_ctc_pd_agrees_with_the_euler_lagrange_plant_at_friction_one():
    dist = Sum(parts=[Sinusoid(amplitude=(10.0, 10.0, 4.0), frequency=1.0), Step(value=(4.0, 4.0, 2.0), start=1.0)])
    a = _paper(duration=4.0, disturbance=dist)
    b = _paper(MujocoPlant(), duration=4.0, disturbance=dist)
    assert b.status == "completed" and b.info["engine"] == "reference" and b.info["plant"] == "mujoco"
    ma, mb = compute_metrics(a, steady_state_from=2.0), compute_metrics(b, steady_state_from=2.0)
    for key in ("l2.eta1", "l2.eta2"):
        assert mb[key] == pytest.approx(ma[key], rel=0.02)
    assert np.max(np.hypot(a["x"] - b["x"], a["y"] - b["y"])) < 5e-3  # [m]
    assert np.max(np.abs(a["theta"] - b["theta"])) < 1e-3  # [rad]
    assert 0 < mb["slip.lat_rms"] < 1e-3 and mb["plant.friction"] == 1.0


def test_low_friction_slips_sideways_under_the_lateral_disturbance():
    dist = Sinusoid(amplitude=(10.0, 10.0, 4.0), frequency=1.0)
    hi = compute_metrics(_paper(MujocoPlant(friction=1.0), duration=2.0, disturbance=dist))
    lo = compute_metrics(_paper(MujocoPlant(friction=0.1), duration=2.0, disturbance=dist))
    assert lo["slip.lat_rms"] > 20 * hi["slip.lat_rms"] and lo["slip.lat_rms"] > 1e-2  # [m/s]
    assert lo["slip.lat_peak"] >= lo["slip.lat_rms"] and lo["plant.friction"] == 0.1


def test_the_same_plant_object_runs_twice_identically():
    plant = MujocoPlant()
    a, b = _paper(plant, duration=0.5), _paper(plant, duration=0.5)
    for name in SIGNALS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_encoder_run_on_mujoco_completes_close_to_lagrange():
    kw = dict(
        robot=rb.make_robot(),
        controller=CTCPD(),
        trajectory=PAPER_REFERENCE,
        sim=_sim(2.0),
        measurement=MeasurementNoise(encoder_cpr=4096),
        initial=InitialCondition(offset=(0.05, 0.05)),
    )
    a = simulate(**kw, rng=np.random.default_rng(0))
    b = simulate(**kw, rng=np.random.default_rng(0), plant=MujocoPlant())
    assert b.status == "completed"
    ma, mb = compute_metrics(a), compute_metrics(b)
    assert mb["l2.eta1"] == pytest.approx(ma["l2.eta1"], rel=0.05)


class _Wild:
    """A controller (reference loop) that asks for an absurd torque ``tau_bar`` [N, N m]."""

    log: dict = {}

    def __init__(self, tau_bar):
        self.tau_bar = tau_bar

    def reset(self, *, dt, n_steps):
        self.log = {k: np.zeros((n_steps, 2)) for k in ("s", "frac1", "frac2", "chi")}
        self.log.update({k: np.zeros(n_steps) for k in ("w_hat_norm", "mu_hat", "delta")})

    def step(self, eta, eta_dot, nu):
        return np.array([self.tau_bar, -self.tau_bar])


@pytest.mark.parametrize(
    "tau_bar,why",
    [
        (1e25, "mjWARN_BADCTRL"),  # a control MuJoCo would zero
        (1e9, "MuJoCo flagged the simulation unstable (mjWARN_BADQACC x1)"),  # MuJoCo resets its data
    ],
)
def test_mujoco_instability_stops_the_run_as_diverged_with_the_reason(tau_bar, why, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    res = _paper(MujocoPlant(), controller=_Wild(tau_bar), duration=0.5, tau_max=1e300)
    assert res.status == "diverged" and why in res.reason and "\n" not in res.reason
    assert res.t_end < 0.01
    assert not list(tmp_path.iterdir())  # MuJoCo's warnings go to the log, not to MUJOCO_LOG.TXT here


# ---------------------------------------------------------------------------------------------
# bad input: one line naming the key
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw,key",
    [
        (dict(friction=0.0), "plant.friction=0.0"),
        (dict(friction=-1.0), "plant.friction=-1.0"),
        (dict(friction=math.nan), "plant.friction=nan"),
        (dict(wheel_mass=0.0), "plant.wheel_mass"),
        (dict(caster_offset=-0.1), "plant.caster_offset"),
        (dict(impratio=0.5), "plant.impratio"),
        (dict(integrator="rk4"), "plant.integrator='rk4': must be one of Euler, RK4"),
    ],
)
def test_bad_plant_values_name_the_key(kw, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as exc:
        MujocoPlant(**kw)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "plant,robot,key",
    [
        (dict(wheel_mass=6.0), dict(m=10.0), "plant.wheel_mass=6.0"),
        (dict(), dict(inertia=0.1), "robot.inertia=0.1"),
        (dict(caster_offset=0.05), dict(h=0.1), "plant.caster_offset=0.05"),
    ],
)
def test_a_robot_the_mjcf_cannot_hold_names_the_key(plant, robot, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        MujocoPlant(**plant).check(robot=rb.make_robot(**robot), sim=_sim())


def test_an_mjcf_mujoco_rejects_is_one_line(monkeypatch):
    monkeypatch.setattr(mf, "mjcf", lambda p, **kw: "<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"^plant: MuJoCo rejected the MJCF") as exc:
        MujocoPlant().check(robot=rb.make_robot(), sim=_sim())
    assert "\n" not in str(exc.value)


def test_without_the_extra_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(ValueError, match=r"plant=mujoco needs the mujoco package: pip install 'nhmr-exp\[mujoco\]'"):
        MujocoPlant()


# ---------------------------------------------------------------------------------------------
# through the config and the command line
# ---------------------------------------------------------------------------------------------


def test_plant_mujoco_run_logs_and_reports_the_slip(cli, tmp_path):
    import json

    from nhmr_exp.recording import read_run

    res = cli("run", "plant=mujoco", "plant.friction=0.1", "controller=ctc_pd", "sim.duration=1", "hydra.run.dir=out")
    assert res.exit_code == 0, res.output
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rec["status"] == "completed" and rec["plant"] == "mujoco" and rec["engine"] == "reference"
    m = rec["metrics"]
    assert m["plant.friction"] == 0.1 and m["slip.lat_rms"] > 0 and {"slip.right_rms", "slip.left_rms"} <= set(m)
    run = read_run(tmp_path / "out" / "run.mcap")
    np.testing.assert_allclose(np.sqrt(np.mean(run.signals()["slip_lat"] ** 2)), m["slip.lat_rms"], rtol=1e-9)


def test_default_plant_is_lagrange_without_slip_columns(cli, tmp_path):
    import json

    res = cli("run", "controller=ctc_pd", "sim.duration=0.5", "log=off", "hydra.run.dir=out")
    assert res.exit_code == 0, res.output
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rec["plant"] == "lagrange" and rec["engine"] == "fast"
    assert not any(k.startswith(("slip.", "plant.")) for k in rec["metrics"])


@pytest.mark.parametrize(
    "override,expected",
    [
        ("plant.friction=0", "plant.friction=0: must be a finite number > 0"),
        ("robot.b=0", "robot.b=0.0: must be a finite number > 0"),
        ("plant.caster_offset=0.05", "plant.caster_offset=0.05: must exceed robot.h=0.1"),
        ("sim.engine=fast", "sim.engine='fast': the compiled loop cannot run the mujoco plant"),
    ],
)
def test_bad_plant_input_is_one_line_exit_2(cli, override, expected):
    res = cli("run", "plant=mujoco", override, "sim.duration=1")
    assert res.exit_code == 2 and expected in res.output and "Traceback" not in res.output
    assert len([ln for ln in res.output.splitlines() if ln.startswith("error:")]) == 1


def test_plant_mujoco_without_the_extra_names_it(cli, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    res = cli("run", "plant=mujoco", "sim.duration=1")
    assert res.exit_code == 2 and "pip install 'nhmr-exp[mujoco]'" in res.output and "Traceback" not in res.output


PLANT_OPTIONS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "conf" / "plant").glob("*.yaml"))


@pytest.mark.parametrize("option", PLANT_OPTIONS)
def test_every_plant_option_composes_and_builds(compose, option):
    from nhmr_exp.experiment import build

    exp = build(compose([f"plant={option}"]))
    assert exp.plant.name == ("lagrange" if option == "lagrange" else "mujoco")
    assert set(exp.plant.signals) <= set(SIGNALS) and set(exp.plant.signals) <= {
        f for fields in exp.channels.values() for f in fields
    }
