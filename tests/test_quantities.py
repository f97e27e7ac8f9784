"""The one table of the report's quantities: every table and figure takes its quantities from it."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from nhmr_exp.report import outputs, robustness, studies, table1
from nhmr_exp.report.jobs import per_run
from nhmr_exp.report.quantities import QUANTITIES

RUN = {
    "l2.eta1": 0.01,
    "l2.eta2": 0.02,
    "peak_tau.right": -3.0,
    "peak_tau.left": 2.0,
    "peak_tau": 3.0,
    "energy": 4.0,
    "chattering.right": 1.0,
    "chattering.left": 3.0,
}


def test_one_run_and_a_frame_give_the_same_values():
    frame = pd.DataFrame([RUN, {**RUN, "peak_tau.right": math.nan, "peak_tau.left": math.nan, "peak_tau": 7.0}])
    values = per_run(frame)
    assert list(values) == list(QUANTITIES)
    assert [QUANTITIES[q].of_run(RUN) for q in QUANTITIES] == [0.01, 0.02, 3.0, 4.0, 2.0]
    np.testing.assert_array_equal(values["peak_tau"], [3.0, 7.0])  # the combined metric where the wheels are missing
    np.testing.assert_array_equal(values["chattering"], [2.0, 2.0])  # mean of both wheels
    assert math.isnan(QUANTITIES["energy"].of_run({"energy": "not a number"}))


def test_headings_follow_the_table():
    assert QUANTITIES["peak_tau"].heading() == "Peak \\|τ\\| [N·m]"
    assert QUANTITIES["peak_tau"].heading(capital=False, markdown=False) == "peak |τ| [N·m]"
    assert QUANTITIES["L2_eta1"].heading(unit=False) == "L² η1"


def test_every_table_lists_the_quantities_of_the_table_in_its_order():
    keys = tuple(QUANTITIES)
    assert table1._QUANTITIES == robustness.ROBUST_QUANTITIES == studies.QUANTITIES == keys
    assert [q for q, _, _ in table1._TEX_COLUMNS] == list(keys)
    assert outputs._QUANTITY_HEADER == [q.heading() for q in QUANTITIES.values()]
    md = table1.table1_markdown(table1.table1(pd.DataFrame([{**RUN, "controller": "x", "status": "completed"}])))
    header = md.splitlines()[0]
    for q in QUANTITIES.values():
        assert q.heading() in header or q.heading() + " (ours)" in header
