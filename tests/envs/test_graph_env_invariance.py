"""The R2R graph-world TopoNavEnv's fixed-seed rollouts: equal to the golden records, and the same with the
readable torch topological map (``map_backend="torch"``) as with the numba kernels.

``data/graph_env_rollouts.pkl.gz`` holds the records of ``_graph_rollout_record.CASES`` (random legal actions
with teleport, random actions with control and noisy / dropped oracle waypoints, the expert; resets included):
every key of every step (observations, rewards, expert actions, metrics incl. nDTW at episode end, done flags),
the poses and the recorded path, bit for bit. Large float tensors are stored as hashes, so the file is tied to the
CPU kernels that rounded them: regenerate it when a change is meant to alter rollouts (say so in the commit), or
on a machine whose torch/BLAS kernels round differently, with

    PYTHONPATH=src python tests/envs/_graph_rollout_record.py tests/envs/data/graph_env_rollouts.pkl.gz

(run it on the code before a change, then the change must keep this test passing).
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
    reason=f"real R2R-CE / MP3D data absent under {data_root()}; see docs/data.md §1",
)

sys.path.insert(0, str(Path(__file__).parent))
import _kernels as K
import _graph_rollout_record as R

GOLDEN = Path(__file__).parent / "data" / "graph_env_rollouts.pkl.gz"


@pytest.fixture(scope="module")
def golden() -> dict:
    with gzip.open(GOLDEN, "rb") as f:
        return pickle.load(f)


def _ended(rec: dict) -> int:
    return sum(bool(s["next/done"][2] != bytes(len(s["next/done"][2]))) for s in rec["steps"])


@pytest.mark.parametrize("case", list(R.CASES))
def test_graph_rollout_equals_golden_records(golden, case):
    K.skip_unless_recorded_here(golden, GOLDEN.name)
    now = R.record(case)
    assert now["fingerprint"] == golden[case]["fingerprint"], "the val_unseen episodes differ from the golden file's"
    assert _ended(now) > 0, "no episode ended: the metrics at episode end are not covered"
    diffs = R.compare(golden[case], now)
    assert not diffs, f"{case}: {len(diffs)} differences, first: {diffs[:8]}"


def test_torch_map_backend_gives_the_same_graph_rollout():
    """Reference vs backend at the env level, on the graph world (up to 13 candidates per step, many merges)."""
    now = R.record("teleport_random")
    assert _ended(now) > 0
    diffs = R.compare(now, R.record("teleport_random", map_backend="torch"))
    assert not diffs, f"{len(diffs)} differences, first: {diffs[:8]}"


if __name__ == "__main__":
    pytest.main([__file__])
