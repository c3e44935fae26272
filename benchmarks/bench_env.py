"""TopoNavEnv benchmarks: trivial policies on a split, and env speed (steps/s, time split, collectors, memory).

    python benchmarks/bench_env.py policies --split val_unseen --num-envs 16 [--world house_r2rlang]
    python benchmarks/bench_env.py speed --num-envs 8 32 --steps 30 [--renderers numba torch]
    python benchmarks/bench_env.py speed --num-envs 32 --encoders efficientnet_lite0 \
        --perception efficientnet_input_size=64 efficientnet_bf16=true efficientnet_channels_last=true
    python benchmarks/bench_env.py collectors --num-envs 8 --frames 512

High-level steps/s counts agent decisions (B x batched env steps) per wall second. Torch runs one thread
unless ``--threads N`` (the machine's 2 cores are shared; multi-threaded small ops stall there).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch
import yaml

torch.set_num_threads(1)

from etp_rl.envs import env_config, make_env  # noqa: E402
from etp_rl.envs import CURRENT_NODE  # noqa: E402
from etp_rl.envs.contract import ACTION_MASK, EXPERT_ACTION, GHOST_OBS, POS_FTS, RGB_FEATS  # noqa: E402


def policy_fn(name: str, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)

    def expert(td):
        return td.set("action", td[EXPERT_ACTION].clone())

    def stop(td):
        return td.set("action", torch.zeros(td.batch_size, dtype=torch.long))

    def random(td):
        return td.set("action", torch.multinomial(td[ACTION_MASK].float(), 1, generator=gen).squeeze(-1))

    def forward(td):
        """The legal ghost most straight ahead (max cos heading) among those seen from the current node (all
        legal ghosts if none is); STOP only when nothing else is legal (or at the step limit)."""
        m = td[ACTION_MASK].clone()
        ghosts = m.clone()
        ghosts[:, 0] = False
        nv = td[RGB_FEATS].shape[1]
        seen = (td[GHOST_OBS][..., 0] == (td[CURRENT_NODE] - 1)[:, None, None]).any(-1)  # [B,Ng]
        here = ghosts.clone()
        here[:, 1 + nv:] &= seen
        ghosts = torch.where(here.any(-1, keepdim=True), here, ghosts)
        score = td[POS_FTS][..., 1].masked_fill(~ghosts, -10.0)
        a = score.argmax(-1)
        return td.set("action", torch.where(ghosts.any(-1), a, 0))

    return {"expert": expert, "stop": stop, "random": random, "forward": forward}[name]


def play_split(env, policy, max_iters: int = 100000) -> list[dict[str, float]]:
    """Every episode of a sequential env exactly once; per-episode metrics."""
    td = env.reset()
    res: dict[int, dict[str, float]] = {}
    for _ in range(max_iters):
        out, td = env.step_and_maybe_reset(policy(td))
        done = out["next", "done"].squeeze(-1) & (out["dataset_index"] >= 0)
        for r in done.nonzero().flatten().tolist():
            res[int(out["dataset_index"][r])] = {k: float(v[r]) for k, v in out["next", "metrics"].items()}
        if env.exhausted and not bool((td["dataset_index"] >= 0).any()):
            break
    return list(res.values())


def mean(rs, k):
    return sum(r[k] for r in rs) / max(len(rs), 1)


def cmd_policies(a) -> None:
    rows = {}
    for name in a.policies:
        env = make_env({"world": a.world, "split": a.split, "num_envs": a.num_envs, "schedule": "sequential",
                        "back_algo": a.back_algo}, max_episodes=a.max_episodes)
        t = time.perf_counter()
        rs = play_split(env, policy_fn(name))
        dt = time.perf_counter() - t
        rows[name] = {m: round(mean(rs, m), 3) for m in ("success", "spl", "oracle_success", "distance_to_goal",
                                                         "path_length", "num_steps", "ndtw")}
        rows[name]["episodes"] = len(rs)
        rows[name]["seconds"] = round(dt, 1)
        print(name, json.dumps(rows[name]), flush=True)
    print("| policy | SR | SPL | OSR | NE (m) | TL (m) | steps | nDTW | episodes |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n, r in rows.items():
        print(f"| {n} | {r['success']:.2f} | {r['spl']:.2f} | {r['oracle_success']:.2f} | {r['distance_to_goal']:.2f} | "
              f"{r['path_length']:.2f} | {r['num_steps']:.1f} | {r['ndtw']:.2f} | {r['episodes']} |")


def sampled_env(cfg: dict, n: int = 64, seed: int = 0, **kw):
    """make_env on ``n`` start/goal pairs sampled from the current houses of the split (independent of the
    episode files, which the house generator may be rewriting)."""
    import math

    from etp_rl.data.episode import Goal, Instruction, VLNEpisode

    c = env_config(cfg)
    from etp_rl.envs.factory import make_sim_settings
    from etp_rl.sim.house import HouseSim

    sim = HouseSim(c.world, c.num_envs, make_sim_settings(c), renderer=c.sim.renderer)
    sids = sim.world.scene_ids(c.split)
    eps = []
    g = torch.Generator().manual_seed(seed)
    for i in range(n):
        sid = sids[i % len(sids)]
        p = sim.sample_navigable_points(sid, 2, seed=seed * 7919 + i)
        yaw = float(torch.rand(1, generator=g)) * 2 * math.pi
        s, t = tuple(p[0].tolist()), tuple(p[1].tolist())
        eps.append(VLNEpisode(i, i, sid, s, (0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)),
                              Instruction("walk to the goal"), (Goal(t, 3.0),), (s, t)))
    return make_env(c, sim=sim, episodes=eps, **kw)


def time_env(env, steps: int, policy) -> tuple[float, dict[str, float], int]:
    td = env.reset()
    for _ in range(3):  # warm-up
        _, td = env.step_and_maybe_reset(policy(td))
    for k in env.timings:
        env.timings[k] = 0.0
    t, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        out, td = env.step_and_maybe_reset(policy(td))
    dt = time.perf_counter() - t
    env.cpu_seconds = time.process_time() - c  # process CPU time: far less inflated by other jobs than wall
    return dt, dict(env.timings), out.bytes()


def cmd_speed(a) -> None:
    print(f"load average: {os.getloadavg()}; {torch.get_num_threads()} torch thread(s)")
    for enc in a.encoders:
        for B in a.num_envs:
            for ren in a.renderers:  # side by side: the same episodes and seed with each renderer
                perception = {"rgb_encoder": enc, **a.perception}
                env = sampled_env({"split": a.split, "num_envs": B, "perception": perception,
                                   "sim": {"renderer": ren}})
                dt, tm, nbytes = time_env(env, a.steps, policy_fn("random"))
                sps = a.steps * B / dt
                other = dt - sum(tm.values())
                split = ", ".join(f"{k} {v / dt:.0%}" for k, v in tm.items() if v > 0) + f", other {other / dt:.0%}"
                cps = a.steps * B / env.cpu_seconds
                print(f"| {enc} | {ren} | B={B} | {sps:.0f} steps/s ({cps:.0f} per CPU-s) | {split} | step td "
                      f"{nbytes / 2**20:.1f} MiB |", flush=True)


class Rand(torch.nn.Module):
    """Uniform legal action (module level: workers unpickle it; one parameter for the weight sync)."""

    def __init__(self):
        super().__init__()
        self.unused = torch.nn.Linear(1, 1)

    def forward(self, mask):
        return torch.multinomial(mask.reshape(-1, mask.shape[-1]).float(), 1).reshape(mask.shape[:-1])


def cmd_collectors(a) -> None:
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.weight_update import SharedMemWeightSyncScheme

    print(f"load average: {os.getloadavg()}")
    B, frames = a.num_envs[0], a.frames
    pol = TensorDictModule(Rand(), in_keys=["action_mask"], out_keys=["action"])
    cfg = {"split": a.split, "num_envs": B}
    if not a.workers_only:
        _bare_vs_collector(cfg, pol, B, frames)
    _workers(cfg, pol, frames)


def _bare_vs_collector(cfg, pol, B, frames) -> None:
    from torchrl.collectors import Collector

    env = sampled_env(cfg)
    td = env.reset()
    t = time.perf_counter()
    for _ in range(frames // B):
        _, td = env.step_and_maybe_reset(pol(td))
    bare = time.perf_counter() - t
    # env.rollout
    t = time.perf_counter()
    env.rollout(frames // B, pol, break_when_any_done=False)
    ro = time.perf_counter() - t
    # single-process collector
    c = Collector(lambda: sampled_env(cfg), pol, frames_per_batch=frames, total_frames=2 * frames,
                  auto_register_policy_transforms=False)
    it = iter(c)
    next(it)  # warm-up batch
    t = time.perf_counter()
    next(it)
    col = time.perf_counter() - t
    c.shutdown()
    print(f"bare loop {frames / bare:.0f} steps/s, env.rollout {frames / ro:.0f}, Collector {frames / col:.0f} "
          f"(collector/bare time ratio {col / bare:.2f})", flush=True)


def _workers(cfg, pol, frames) -> None:
    """2 workers vs 1 (each worker B envs, same frames per worker)."""
    from torchrl.collectors import Collector
    from torchrl.weight_update import SharedMemWeightSyncScheme

    res = {}
    for w in (1, 2):
        fns = [sampled_env] * w
        kw = [{"cfg": cfg, "worker_id": i, "num_workers": w} for i in range(w)]
        c = Collector(fns, pol, num_collectors=w, sync=True, frames_per_batch=frames * w, total_frames=3 * frames * w,
                      create_env_kwargs=kw, auto_register_policy_transforms=False,
                      weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
        it = iter(c)
        next(it)
        t = time.perf_counter()
        next(it)
        next(it)
        res[w] = 2 * frames * w / (time.perf_counter() - t)
        c.shutdown()
        print(f"{w} worker(s): {res[w]:.0f} steps/s", flush=True)
    print(f"2 workers / 1 worker: {res[2] / res[1]:.2f}x")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["policies", "speed", "collectors"])
    p.add_argument("--world", default="house_default", help="house world of the policies mode")
    p.add_argument("--split", default="val_unseen")
    p.add_argument("--num-envs", type=int, nargs="+", default=[16])
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--frames", type=int, default=256)
    p.add_argument("--back-algo", default="control")
    p.add_argument("--workers-only", action="store_true")
    p.add_argument("--max-episodes", type=int, default=-1, help="first N episodes of the split (-1: all)")
    p.add_argument("--policies", nargs="+", default=["expert", "stop", "random", "forward"])
    p.add_argument("--encoders", nargs="+", default=["fast", "efficientnet_lite0"])
    p.add_argument("--perception", nargs="*", default=[], metavar="KEY=VALUE",
                   help="env.perception overrides of the speed mode, e.g. efficientnet_bf16=true")
    p.add_argument("--renderers", nargs="+", default=["numba"], help="house renderers for speed: numba torch")
    p.add_argument("--threads", type=int, default=1, help="torch threads (speed mode; default 1)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    a.perception = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in a.perception)}
    if a.mode == "policies":
        a.num_envs = a.num_envs[0]
    {"policies": cmd_policies, "speed": cmd_speed, "collectors": cmd_collectors}[a.mode](a)


if __name__ == "__main__":
    main()
