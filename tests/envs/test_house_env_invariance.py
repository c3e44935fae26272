"""The house-world TopoNavEnv gives bit-identical fixed-seed rollouts to the code before the env speed-up.

``data/house_rollouts_before.pkl.gz`` was recorded with commit d5c8a61 (before the batched geodesics, the
directed Dijkstra, the lean ``HouseSim.step`` and the incremental scene stacking) by
``PYTHONPATH=<d5c8a61 checkout>/src python tests/envs/_rollout_record.py data/house_rollouts_before.pkl.gz``:
teleport, control, control without sliding + RxR expert + best-stop-node, and control without sliding for an
RxR-CE-like agent (0.18 m, 30 deg; its forward steps collide, so tryout runs), with resets. Every key
of every step (observations, rewards, expert actions, metrics, done flags), the poses, collision counters, the
low-level path and step count must match.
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
import _rollout_record as R

FIXTURE = Path(__file__).parent / "data" / "house_rollouts_before.pkl.gz"


@pytest.fixture(scope="module")
def before() -> dict:
    with gzip.open(FIXTURE, "rb") as f:
        return pickle.load(f)


@pytest.mark.parametrize("case", list(R.CASES))
def test_rollout_bit_identical_to_before(before, case):
    now = R.record(case)
    if now["fingerprint"] != before[case]["fingerprint"]:
        pytest.skip(f"house_default episodes differ from those {FIXTURE.name} was recorded on (world regenerated)")
    diffs = R.compare(before[case], now)
    assert not diffs, f"{case}: {len(diffs)} differences, first: {diffs[:8]}"


if __name__ == "__main__":
    pytest.main([__file__])
