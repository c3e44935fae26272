"""The R2R graph-world TopoNavEnv gives bit-identical fixed-seed rollouts to the code before its speed-up.

``data/graph_rollouts_before.pkl.gz`` was recorded with commit 2d82425 (before the numba map update, the numba
FastDTW and the node-index geodesics) by ``python tests/envs/_graph_rollout_record.py
data/graph_rollouts_before.pkl.gz``: random legal actions with teleport, random actions with control and noisy /
dropped oracle waypoints, and the expert, with resets. Every key of every step (observations, rewards, expert
actions, metrics incl. nDTW at episode end, done flags), the poses and the recorded path must match.
"""

from __future__ import annotations

import gzip
import pickle
import sys
from pathlib import Path

import pytest

from etp_rl.paths import data_root

pytestmark = pytest.mark.skipif(
    not (data_root() / "r2r_ce" / "R2R_VLNCE_v1-3_preprocessed" / "val_unseen" / "val_unseen_gt.json.gz").is_file(),
    reason=f"real R2R-CE / MP3D data absent under {data_root()}; see README 'Real data: R2R on MP3D graphs'",
)

sys.path.insert(0, str(Path(__file__).parent))
import _graph_rollout_record as R

FIXTURE = Path(__file__).parent / "data" / "graph_rollouts_before.pkl.gz"


@pytest.fixture(scope="module")
def before() -> dict:
    with gzip.open(FIXTURE, "rb") as f:
        return pickle.load(f)


@pytest.mark.parametrize("case", list(R.CASES))
def test_graph_rollout_bit_identical_to_before(before, case):
    now = R.record(case)
    assert now["fingerprint"] == before[case]["fingerprint"], "the val_unseen episodes differ from the fixture's"
    n_done = sum(bool(s["next/done"][2] != bytes(len(s["next/done"][2]))) for s in now["steps"])
    assert n_done > 0, "no episode ended: the metrics at episode end are not covered"
    diffs = R.compare(before[case], now)
    assert not diffs, f"{case}: {len(diffs)} differences, first: {diffs[:8]}"
