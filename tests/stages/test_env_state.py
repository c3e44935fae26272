"""``TopoNavEnv.state_dict`` / ``EpisodeScheduler.state_dict`` continue the same episode stream, and a
checkpoint of the earlier flat layout (the scheduler's fields beside the env generator) still restores."""

from __future__ import annotations

from pathlib import Path

import torch

from _box_world import box_cfg
from etp_rl.runtime import rng_state
from etp_rl.stages.checkpoints import StageCheckpoints
from etp_rl.stages.common import RunContext, build_env


def _env(group_size: int = 2):
    cfg = box_cfg("rft", Path("/nonexistent"), "env.waypoint_aug=true")
    return build_env(cfg, split="train", num_envs=4, schedule="shuffle", group_size=group_size, seed=3)


def _stream(env, n: int) -> list[list[int]]:
    """Episode ids of ``n`` resets, and a draw from the env generator after each."""
    out = []
    for _ in range(n):
        td = env.reset()
        out.append(td["episode_id"].tolist() + td["dataset_index"].tolist()
                   + [int(torch.randint(1000, (1,), generator=env._gen))])
    return out


def test_state_dict_continues_the_stream():
    a = _env()
    _stream(a, 3)
    state = a.state_dict()
    after = _stream(a, 4)
    b = _env()
    b.load_state_dict(state)
    assert _stream(b, 4) == after


def test_flat_env_state_of_old_checkpoints_restores(tmp_path):
    a = _env()
    _stream(a, 2)
    s = a.scheduler
    flat = {"gen": a._gen.get_state(), "sched_gen": s._gen.get_state(), "order": s._order.clone(), "pos": s._pos,
            "counter": s._counter, "slot_resets": s._slot_resets.clone(), "group_draws": dict(s._group_draws)}
    after = _stream(a, 3)
    b = _env()
    ctx = RunContext(run_dir=tmp_path, resume=True)
    ckpts = StageCheckpoints(ctx, "sft", model=torch.nn.Linear(1, 1), env_state=b)
    start = ckpts.restore({"env_state": flat, "rng": rng_state(), "iteration": 7, "best_score": 0.5})
    assert start == 7 and ckpts.best == 0.5
    assert _stream(b, 3) == after


def test_scheduler_exclude_keeps_dataset_indices():
    env = build_env(box_cfg("eval", Path("/nonexistent")), split="val_unseen", num_envs=2, schedule="sequential")
    env.scheduler.exclude([0, 2, 3])
    seen = []
    while True:
        td = env.reset()
        live = td["dataset_index"][td["dataset_index"] >= 0].tolist()
        if not live:
            break
        seen += live
    assert sorted(seen) == [1, 4, 5, 6, 7]
    env.scheduler.exclude(range(8))  # a resumed evaluation that was already complete: nothing to play
    assert bool((env.reset()["dataset_index"] == -1).all())
