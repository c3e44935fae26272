"""``StageCheckpoints.save``: best.pt follows the best score, or the newest checkpoint with always_best."""

from __future__ import annotations

import torch

from etp_rl.runtime import load_checkpoint
from etp_rl.stages.checkpoints import StageCheckpoints
from etp_rl.stages.common import RunContext


def _saves(tmp_path, scores, **kw):
    ctx = RunContext(run_dir=tmp_path, resume=False, keep_checkpoints=10)
    ckpts = StageCheckpoints(ctx, "rft", model=torch.nn.Linear(1, 1))
    written = [ckpts.save(i + 1, s, **kw) for i, s in enumerate(scores)]
    return written, load_checkpoint(tmp_path / "checkpoints" / "best.pt"), ckpts.best


def test_best_pt_is_the_best_scoring_checkpoint(tmp_path):
    written, best, score = _saves(tmp_path, [0.3, 0.5, 0.4])
    assert written == [True, True, False]
    assert (best["iteration"], best["best_score"], score) == (2, 0.5, 0.5)


def test_always_best_follows_the_newest_checkpoint(tmp_path):
    written, best, score = _saves(tmp_path, [0.3, 0.5, 0.4], always_best=True)
    assert written == [True, True, True]
    assert (best["iteration"], best["best_score"], score) == (3, 0.4, 0.4)
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt_*.pt")) == ["ckpt_1.pt", "ckpt_2.pt",
                                                                                      "ckpt_3.pt"]
