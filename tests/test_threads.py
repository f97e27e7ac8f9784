"""The closed loop on a thread pool: bit-identical to serial runs; pre-run checks in bounded memory."""

from __future__ import annotations

import time
import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from nhmr_exp.model import robot as rb
from nhmr_exp.model.controllers import FOSMCRBF, SMCRBF, FOSMCRBFNoChi
from nhmr_exp.model.disturbances import BandLimitedNoise, MeasurementNoise, Sinusoid, Sum
from nhmr_exp.model.simulate import InitialCondition, SimSettings, simulate
from nhmr_exp.model.trajectories import SinusoidYTheta


def _one(i: int, duration: float = 2.0):
    """Simulation i of a batch, built from fresh objects (as a batch job does)."""
    ctrl = [FOSMCRBF, FOSMCRBFNoChi, SMCRBF, FOSMCRBF][i % 4]()
    return simulate(
        robot=rb.make_robot(changes=[{"time": 1.0, "m": 12.0}]),
        controller=ctrl,
        trajectory=SinusoidYTheta(),
        disturbance=Sum(parts=[BandLimitedNoise(), Sinusoid()]),
        sim=SimSettings(duration=duration),
        initial=InitialCondition(offset=(0.1, 0.05), offset_std=(0.02, 0.02)),
        measurement=MeasurementNoise(std_v=(1e-6, 1e-6), std_nu=(1e-5, 1e-5)),
        rng=np.random.default_rng(100 + i),
    )


def test_four_simulations_on_two_threads_equal_serial_bit_for_bit():
    serial = [_one(i) for i in range(4)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        threaded = list(pool.map(_one, range(4)))
    for a, b in zip(serial, threaded):
        assert a.info["engine"] == b.info["engine"] == "fast"
        assert a.status == b.status == "completed"
        assert set(a.signals) == set(b.signals)
        for name in a.signals:
            assert np.array_equal(a[name], b[name]), name
    # the four runs differ from each other (the comparison is not vacuous)
    assert not np.array_equal(serial[0]["eta1"], serial[3]["eta1"])


def test_threads_wall_time_printed(capsys):
    """Wall time of 8 simulations serial and on 2 threads (printed, not asserted)."""
    _one(0, 0.2)
    t0 = time.perf_counter()
    for i in range(8):
        _one(i)
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(_one, range(8)))
    t_threads = time.perf_counter() - t0
    with capsys.disabled():
        print(
            f"\n8 x 2 s simulations: serial {t_serial:.3f} s, 2 threads {t_threads:.3f} s (x{t_serial / t_threads:.2f})"
        )


def test_min_abs_sin_theta_chunked_equals_whole_grid(monkeypatch):
    traj = SinusoidYTheta(a_theta=1.2)
    t = np.linspace(0.0, 30.0, int(30.0 / 1e-3) + 1)
    whole = float(np.min(np.abs(np.sin(traj.evaluate(t)[0][:, 1]))))
    monkeypatch.setattr(SinusoidYTheta, "check_chunk", 4096)
    assert traj.min_abs_sin_theta(30.0, 1e-3) == pytest.approx(whole, rel=1e-12, abs=1e-15)


def test_min_abs_sin_theta_does_not_allocate_the_horizon():
    """2e7 samples would need ~0.5 GB as whole-grid arrays; the chunked check stays small."""
    traj = SinusoidYTheta()
    tracemalloc.start()
    try:
        smin = traj.min_abs_sin_theta(2.0e4, 1e-3)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert 0.9 < smin < 1.0
    assert peak < 32e6, peak


def test_sim_settings_n_steps_for_a_huge_horizon_without_allocating():
    tracemalloc.start()
    try:
        n = SimSettings(dt=1e-3, duration=1e7).n_steps
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert n == 10**10
    assert peak < 1e6
