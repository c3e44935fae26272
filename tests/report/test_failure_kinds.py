"""The four failure kinds partition episodes by the documented rule (etp_rl/report/failure.py)."""

from __future__ import annotations

import pytest

from etp_rl.report import FAILURE_KINDS, failure_kind


def _row(success, oracle, pl):
    return {"success": success, "oracle_success": oracle, "path_length": pl}


@pytest.mark.parametrize("row, d0, kind", [
    (_row(1.0, 1.0, 8.0), 10.0, "success"),
    (_row(0.0, 1.0, 20.0), 10.0, "missed_stop"),
    (_row(0.0, 0.0, 6.9), 10.0, "stopped_early"),   # PL < D0 - 3 m: could not have reached the 3 m disc
    (_row(0.0, 0.0, 7.0), 10.0, "never_near"),      # walked enough, went elsewhere
    (_row(0.0, 0.0, 0.0), 2.0, "never_near"),       # D0 - 3 m < 0: no walk is too short
    (_row(0.0, 0.0, 1.0), None, "never_near"),      # no trace: D0 unknown
])
def test_failure_kind(row, d0, kind):
    assert failure_kind(row, d0) == kind
    assert kind in FAILURE_KINDS


def test_start_distance_reads_the_row_then_the_trace():
    """One D0 for the report and ``etp_rl.failures``: the row's ``geodesic_distance``, else the trace's."""
    from etp_rl.report.failure import start_distance

    trace = {"start_distance": 9.87}
    assert start_distance({"geodesic_distance": 9.8712}, trace) == 9.8712
    assert start_distance({"geodesic_distance": float("nan")}, trace) == 9.87
    assert start_distance({}, trace) == 9.87
    assert start_distance({}, None) is None
