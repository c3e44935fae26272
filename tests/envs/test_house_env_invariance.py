"""The house-world TopoNavEnv's fixed-seed rollouts: equal to the golden records, and the same with the readable
torch topological map (``map_backend="torch"``) as with the numba kernels.

``data/house_env_rollouts.pkl.gz`` holds the records of ``_rollout_record.CASES`` (teleport, control, control
without sliding + RxR expert + best-stop-node, control without sliding for an RxR-CE-like agent whose forward
steps collide so tryout runs; resets included): every key of every step (observations, rewards, expert actions,
metrics, done flags), the poses, collision counters, the low-level path and step count, bit for bit. Large
float tensors are stored as hashes, so the file is tied to the CPU kernels that rounded them: regenerate it when
a change is meant to alter rollouts (say so in the commit), or on a machine whose torch/BLAS kernels round
differently, with

    PYTHONPATH=src python tests/envs/_rollout_record.py tests/envs/data/house_env_rollouts.pkl.gz

(run it on the code before a change, then the change must keep this test passing).
"""

from __future__ import annotations

import gzip
import pickle
import sys
from pathlib import Path

import pytest

from etp_rl.paths import envs_root

pytestmark = pytest.mark.skipif(not (envs_root() / "house_default" / "r2r" / "val_unseen").is_dir(),
                                reason="house_default episodes not generated (run the house world generator)")

sys.path.insert(0, str(Path(__file__).parent))
import _kernels as K
import _rollout_record as R

GOLDEN = Path(__file__).parent / "data" / "house_env_rollouts.pkl.gz"


@pytest.fixture(scope="module")
def golden() -> dict:
    with gzip.open(GOLDEN, "rb") as f:
        return pickle.load(f)


@pytest.mark.parametrize("case", list(R.CASES))
def test_rollout_equals_golden_records(golden, case):
    K.skip_unless_recorded_here(golden, GOLDEN.name)
    now = R.record(case)
    if now["fingerprint"] != golden[case]["fingerprint"]:
        pytest.skip(f"house_default episodes differ from those {GOLDEN.name} was recorded on (world regenerated)")
    diffs = R.compare(golden[case], now)
    assert not diffs, f"{case}: {len(diffs)} differences, first: {diffs[:8]}"


def test_torch_map_backend_gives_the_same_rollout():
    """Reference vs backend at the env level: every record of a control rollout (graph paths walked hop by hop,
    so the distances of every step matter) is bit-identical with the torch map."""
    diffs = R.compare(R.record("control"), R.record("control", map_backend="torch"))
    assert not diffs, f"{len(diffs)} differences, first: {diffs[:8]}"


if __name__ == "__main__":
    pytest.main([__file__])
