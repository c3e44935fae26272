"""DAgger collection speed: TorchRL's RayCollector (local Ray cluster) against the multiprocess Collector, on the
same cores, with the same env factory (``stages.common.build_env``) and the same mixing policy.

    python benchmarks/bench_ray_collector.py --workers 2 --envs-per-worker 4 --batches 6
    python benchmarks/bench_ray_collector.py --address auto ...   # a running Ray cluster (ray.init(address=...))

Counts env steps (agent decisions) per wall second over the batches after the first (worker start-up and
numba compilation are excluded); the planner is ``model=tiny`` at its initial weights, teacher ratio 0.5.
"""

from __future__ import annotations

import argparse
import functools
import json
import time

import torch
from hydra import compose, initialize_config_module
from torchrl.envs.utils import ExplorationType

import etp_rl.config  # noqa: F401
from etp_rl.collectors.dagger import make_dagger_collector, make_dagger_ray_collector
from etp_rl.models import make_actor
from etp_rl.stages.common import build_env, build_planner


def _rate(collector, mixer, batches: int, update) -> float:
    mixer.set_beta(0.5)
    it = iter(collector)
    update()
    next(it)  # warm-up batch: worker start, compilation
    t0, steps = time.perf_counter(), 0
    for _ in range(batches):
        update()
        steps += next(it).numel()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--envs-per-worker", type=int, default=4)
    ap.add_argument("--batches", type=int, default=6)
    ap.add_argument("--address", default=None, help="Ray cluster address (default: start a local one)")
    ap.add_argument("--overrides", nargs="*", default=[], help="config overrides, e.g. env=r2r_graph")
    a = ap.parse_args()
    torch.set_num_threads(1)
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=["device=cpu", *a.overrides])
    k, per = a.workers, a.envs_per_worker
    fns = [functools.partial(build_env, cfg, split="train", num_envs=per, subset="sft", schedule="shuffle", seed=0,
                             worker_id=w, num_workers=k) for w in range(k)]
    env = fns[0]()
    frames = k * per * env.max_steps
    actor = make_actor(build_planner(cfg, env))
    kw = {"frames_per_batch": frames, "total_frames": frames * (a.batches + 2), "reset_at_each_iter": True,
          "exploration_type": ExplorationType.RANDOM}
    out = {"workers": k, "envs_per_worker": per, "frames_per_batch": frames, "world": cfg.env.name}
    mp, mixer = make_dagger_collector(fns, actor, num_collectors=k, sync=True, cat_results="stack", **kw)
    out["multiprocess_steps_per_s"] = _rate(mp, mixer, a.batches, mp.update_policy_weights_)
    mp.shutdown()
    init = {"address": a.address} if a.address else {"num_cpus": k, "include_dashboard": False,
                                                       "log_to_driver": False}
    rc, mixer = make_dagger_ray_collector(fns, actor, ray_init_config=init, remote_config={"num_cpus": 1,
                                                                                          "num_gpus": 0}, **kw)
    out["ray_steps_per_s"] = _rate(rc, mixer, a.batches, rc.update_policy_weights_)
    rc.shutdown()
    out["ray_over_multiprocess"] = out["ray_steps_per_s"] / out["multiprocess_steps_per_s"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
