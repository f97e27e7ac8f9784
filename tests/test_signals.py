"""The one signal table (nhmr_exp.model.signals): the controller logs, the compiled law's log fields
and the result signals are generated from it or checked against it."""

from __future__ import annotations

import numpy as np

from nhmr_exp.model.controllers.law import Law
from nhmr_exp.model.signals import LAW_LOG_FIELDS, LOG_SIGNALS, SIGNALS, allocate_log


def test_every_log_key_has_a_field_of_the_law_record():
    keys = {key for key, _ in LOG_SIGNALS.values()}
    assert keys == set(LAW_LOG_FIELDS)
    assert set(LAW_LOG_FIELDS.values()) <= set(Law._fields)
    # the log fields close the record, in the table's order
    assert tuple(Law._fields[-len(LAW_LOG_FIELDS) :]) == tuple(LAW_LOG_FIELDS.values())


def test_logs_are_allocated_with_the_columns_the_table_reads():
    log = allocate_log(5)
    for name, (key, col) in LOG_SIGNALS.items():
        assert name in SIGNALS
        arr = log[key]
        assert arr.shape == ((5,) if col is None else (5, 2)), (name, arr.shape)
        assert not arr.any()
    assert all(isinstance(a, np.ndarray) for a in log.values())
