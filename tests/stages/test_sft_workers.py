"""``sft.num_collectors=k`` worker processes act with the current teacher ratio from the first iteration on (they
once ran iteration 0 with the mixing policy's initial beta = 1, all expert, and then lagged by one update)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

import _box_world
from _box_world import box_cfg
from etp_rl.stages import sft
from etp_rl.train import run_stage

HERE = Path(__file__).resolve().parent


def test_worker_processes_use_the_scheduled_teacher_ratio(tmp_path, monkeypatch):
    monkeypatch.setattr(sft, "build_env", _box_world.build_env)  # importable by the worker processes
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), str(HERE.parent / "envs"),
                                                      os.environ.get("PYTHONPATH", "")]))
    used = []
    orig = sft.DAggerLoss.forward

    def spy(self, td):
        used.append(float(td["used_expert"].float().mean()))
        return orig(self, td)

    monkeypatch.setattr(sft.DAggerLoss, "forward", spy)
    torch.set_num_threads(1)
    run_stage(box_cfg("sft", tmp_path, "sft.num_iters=2", "sft.num_envs=4", "sft.num_collectors=2",
                      "sft.eval_every=2", "sft.eval_episodes=2", "sft.teacher_initial=0.0", "device=cpu"))
    assert used == [0.0, 0.0]  # teacher ratio 0: no expert action executed, iteration 0 included
