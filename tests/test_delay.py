"""Computation delay of d control periods (sim.control_delay): the applied torque is the computed
one shifted by exactly d periods, in the ring of hardware.actuate and in both closed loops."""

from __future__ import annotations

import numpy as np
import pytest

from nhmr_exp import compose, schema
from nhmr_exp.experiment import ConfigError, build
from nhmr_exp.model import hardware as hw
from nhmr_exp.model.simulate import SimSettings

schema.register()
BASE = ("robot=vomega", "trajectory=eight_xy", "guidance=kinematic", "sim.duration=0.2", "log=off")


def _exp(*overrides):
    return build(compose(list(overrides)))


@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_actuate_applies_the_torque_computed_d_periods_before(d):
    ws = hw.workspace(np.zeros(6), d)
    assert ws.size == hw.WS_SIZE + 2 * d
    computed = [(1.0 + j, -10.0 - j) for j in range(12)]
    applied = [hw.actuate(tr, tl, 0.0, d, ws) for tr, tl in computed]
    assert applied[:d] == [(0.0, 0.0)] * d  # nothing computed yet in the first d periods
    assert applied[d:] == computed[: len(computed) - d]
    assert (ws[hw.WS_TAU], ws[hw.WS_TAU + 1]) == applied[-1]


def test_the_saturation_flag_follows_the_instant_of_the_computation():
    ws = hw.workspace(np.zeros(6), 2)
    hw.actuate(5.0, 0.0, 1.0, 2, ws)
    assert ws[hw.WS_SAT] == 1.0 and ws[hw.WS_NSAT] == 1.0
    assert hw.actuate(0.5, 0.0, 1.0, 2, ws) == (0.0, 0.0)
    assert hw.actuate(0.0, 0.0, 1.0, 2, ws) == (1.0, 0.0)  # the clipped torque, two periods later


@pytest.mark.parametrize("engine", ["fast", "reference"])
@pytest.mark.parametrize("d", [0, 1, 2])
def test_closed_loop_torque_is_shifted_by_exactly_d_periods(engine, d):
    k = 4  # plant steps per control period
    res = _exp(*BASE, f"sim.control_dt={k}e-3", f"sim.control_delay={d}", f"sim.engine={engine}").simulate(
        rng=np.random.default_rng(0)
    )
    assert res.status == "completed"
    tau = res.tau
    assert np.all(tau[: d * k] == 0.0)
    # v_omega: tau_right = (P^T B)^{-1} tau_bar does not depend on theta (r = 0.05 m, b = 0.5 m)
    r, b = 0.05, 0.5
    expect_r = 0.5 * r * res["tau_bar1"] + 0.5 * r * res["tau_bar2"] / b
    n_periods = (tau.shape[0] - 1) // k
    for j in range(n_periods - d):
        for i in range(k):  # held over the whole period
            assert tau[(j + d) * k + i, 0] == pytest.approx(expect_r[j * k], rel=1e-12, abs=1e-15)


def test_true_means_one_period_and_false_none():
    one = _exp(*BASE, "sim.control_delay=1").simulate(rng=np.random.default_rng(0))
    true = _exp(*BASE, "sim.control_delay=true").simulate(rng=np.random.default_rng(0))
    assert np.array_equal(one.tau, true.tau)
    zero = _exp(*BASE, "sim.control_delay=0").simulate(rng=np.random.default_rng(0))
    false = _exp(*BASE, "sim.control_delay=false").simulate(rng=np.random.default_rng(0))
    assert np.array_equal(zero.tau, false.tau)
    assert SimSettings(control_delay=True).delay == 1 and SimSettings(control_delay=2).delay == 2


@pytest.mark.parametrize("value", ["-1", "1.5", "abc", "100000"])
def test_bad_delay_is_a_one_line_error(value):
    with pytest.raises(ConfigError, match=r"^sim.control_delay=.*: must be a whole number of control periods") as exc:
        _exp(*BASE, f"sim.control_delay={value}")
    assert "\n" not in str(exc.value)


def test_the_implementation_report_names_the_delay_in_periods():
    from nhmr_exp.report import implementation as rc

    row = {"control_dt": "0.001", "encoder_cpr": "1024", "tau_limit": "None"}
    assert rc._config_text({**row, "delay": "2"}).endswith("no limit, delay 2 T_c")
    assert rc._config_text({**row, "delay": "True"}).endswith("no limit, delay 1 T_c")
    for none in ("0", "False", ""):
        assert rc._config_text({**row, "delay": none}).endswith("no limit")
