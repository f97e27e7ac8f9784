"""Closed-loop regression on the default (paper) scenario: 20 s, disturbance, friction, payload step.

These are the numbers of Table 1; the golden values live in tests/golden/paper_table1.json
(regenerate with `python tests/closed_loop.py --write`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from closed_loop import GOLDEN, KEYS, VARIANTS, run_variant


@pytest.fixture(scope="module")
def table():
    return {v: run_variant(v) for v in VARIANTS}


def test_every_variant_tracks(table):
    for v, (res, _m) in table.items():
        assert res.status == "completed", (v, res.reason)
        assert np.all(np.isfinite(res.eta)), v
        # bounded error after the transient
        late = res.time >= 5.0
        assert np.max(np.abs(res.eta[late])) < 0.1, v


def test_paper_ordering_on_both_components(table):
    """L2(proposed) < L2(compensator off) < L2(stand-in for [32]) for eta1 and eta2 (Table 1)."""
    m = {v: table[v][1] for v in VARIANTS}
    for key in ("l2.eta1", "l2.eta2"):
        assert m["fosmc_rbf"][key] < m["fosmc_rbf_nochi"][key] < m["smc_rbf"][key], key


def test_proposed_within_paper_order_of_magnitude_with_feasible_torque(table):
    res, m = table["fosmc_rbf"]
    assert m["l2.eta1"] <= 0.03 and m["l2.eta2"] <= 0.045
    # a 10 kg robot with 5 cm wheels: a few N m per wheel is what a geared DC motor delivers
    assert m["peak_tau"] < 5.0


def test_matches_golden_values(table):
    golden = json.loads(GOLDEN.read_text())
    for v in VARIANTS:
        rtol = golden["rtol"][v]
        res, m = table[v]
        g = golden["values"][v]
        assert res.status == g["status"]
        for k in KEYS:
            assert m[k] == pytest.approx(g[k], rel=rtol), (v, k)


def test_plain_gl_start_up_torque_is_visible():
    """definition=gl (the paper's plain GL) asks for a start-up torque orders of magnitude larger."""
    res_r, m_r = run_variant("fosmc_rbf", ["sim.duration=2.0", "sim.steady_state_from=1.0"])
    res_g, m_g = run_variant("fosmc_rbf", ["sim.duration=2.0", "sim.steady_state_from=1.0", "gains.definition=gl"])
    assert res_g.status == "completed"
    assert m_g["peak_tau"] > 100 * m_r["peak_tau"]
    # the peak is at start-up
    k = int(np.argmax(np.abs(res_g.tau).max(axis=1)))
    assert res_g.time[k] < 0.01
