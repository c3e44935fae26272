"""Eval folders on the box world (a tiny planner, 8 val_unseen episodes), shared by the report tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "stages"))

from _box_world import box_cfg  # noqa: E402

from etp_rl.train import run_stage  # noqa: E402


@pytest.fixture(scope="session")
def eval_runs(tmp_path_factory):
    """``(plain, shuffled)``: planner evaluations without / with shuffled instructions (reports written)."""
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("report_runs")
    run_stage(box_cfg("pretrain", d / "pre", "pretrain.num_steps=4", "pretrain.num_collect_episodes=8",
                      "pretrain.val_samples=4", "pretrain.val_every=4", "pretrain.batch_size=8"))
    out = []
    for name, extra in (("plain", ()), ("shuffled", ("eval.shuffle_instructions=true",))):
        run_stage(box_cfg("eval", d / name, "eval.num_envs=4", "eval.split=val_unseen",
                          f"init_from={d / 'pre'}", *extra))
        out.append(d / name)
    return tuple(out)
