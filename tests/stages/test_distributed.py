"""torchrun with 2 CPU processes (gloo): gradients are averaged (ranks end with identical weights although
each played different episodes) and only rank 0 writes the run folder."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def test_two_process_sft_keeps_ranks_in_sync(tmp_path):
    worker = Path(__file__).with_name("_ddp_worker.py")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29517",
           str(worker), str(tmp_path)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stderr[-3000:]
    r0 = json.loads((tmp_path / "rank0.json").read_text())
    r1 = json.loads((tmp_path / "rank1.json").read_text())
    assert r0["world"] == r1["world"] == 2
    assert r0["backend"] == r1["backend"] == "gloo" and r0["device"] == r1["device"] == "cpu"
    assert r0["sum"] == pytest.approx(r1["sum"], rel=1e-6) and r0["abs"] == pytest.approx(r1["abs"], rel=1e-6)
    ckpts = sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir())
    assert ckpts == ["best.pt", "ckpt_2.pt"]
    rows = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert len(rows) == 2  # one writer


if __name__ == "__main__":
    pytest.main([__file__])
