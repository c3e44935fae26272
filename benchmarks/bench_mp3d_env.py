"""TopoNavEnv on the real MP3D graphs: speed, trivial baselines and data checks on R2R val_unseen.

    python benchmarks/bench_mp3d_env.py speed      [--batch 32] [--steps 100] [--threads 1]
    python benchmarks/bench_mp3d_env.py workers    [--batch 32] [--frames 3200]
    python benchmarks/bench_mp3d_env.py baselines  [--split val_unseen] [--batch 32] [--limit N]
    python benchmarks/bench_mp3d_env.py data       [--split val_unseen]

``speed``: high-level steps/s of the whole env (expert actions, blind features, shuffle schedule) with the
env's time breakdown, next to the graph backend alone (featuriser + oracle waypoints + edge moves + expert
geodesics, the part ``MP3DGraphSim`` owns). ``workers``: the same env (expert actions) in a torchrl
``Collector`` with 1 and with 2 worker processes (B envs each, episodes sharded), steps/s of both.
``baselines``: every episode of the split once (sequential) with the
expert, STOP at once, a uniformly random legal action, and "the most forward candidate" (largest cos of the
relative heading among legal ghosts): ``forward`` until STOP is forced (step limit / no ghost), ``forward_k4``
for 4 moves and then STOP. ``data``: R2R-CE -> viewpoint mapping statistics,
nDTW of the GT locations against themselves, nDTW of the graph reference path against the GT locations, and
the graph geodesic minus ``info.geodesic_distance``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from etp_rl import metrics as M
from etp_rl.envs.contract import ACTION_MASK, EPISODE_ID, EXPERT_ACTION, POS_FTS
from etp_rl.envs.mp3d_graph import load_graph_split, make_r2r_graph_env


def _load() -> str:
    return "loadavg(1,5,15 min)=" + ",".join(f"{x:.1f}" for x in os.getloadavg()) + f" on {os.cpu_count()} cores"


def policy_action(name: str, td, gen: torch.Generator, env=None) -> torch.Tensor:
    mask = td[ACTION_MASK]
    if name == "expert":
        return td[EXPERT_ACTION]
    if name == "stop":
        return torch.zeros(mask.shape[0], dtype=torch.long)
    if name == "random":
        return torch.multinomial(mask.float(), 1, generator=gen).squeeze(1)
    if name in ("forward", "forward_k4"):
        ghosts = mask.clone()
        ghosts[:, 0] = False
        score = torch.where(ghosts, td[POS_FTS][..., 1], -float("inf"))  # cos(relative heading)
        stop = ~ghosts.any(1)
        if name == "forward_k4":  # 4 moves, then STOP (R2R paths have 4-7 viewpoints: 3-6 moves)
            stop |= env.num_decisions >= 4
        return torch.where(stop, 0, score.argmax(1))
    raise ValueError(name)


def run_policy(env, name: str, n_episodes: int, seed: int = 0) -> dict[str, float]:
    """Play until ``n_episodes`` real episodes finished; mean of every metric over them."""
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()
    rows: list[dict[str, float]] = []
    seen: set[int] = set()
    while len(rows) < n_episodes:
        td["action"] = policy_action(name, td, gen, env)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        done = nxt["done"].squeeze(-1) & (nxt[EPISODE_ID] >= 0)
        for i in done.nonzero().flatten().tolist():
            eid = int(nxt[EPISODE_ID][i])
            if eid in seen:
                continue
            seen.add(eid)
            rows.append({k: float(v[i]) for k, v in nxt["metrics"].items()})
        if env.exhausted and not (td[EPISODE_ID] >= 0).any():
            break
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]} | {"episodes": len(rows)}


def bench_speed(a) -> None:
    torch.set_num_threads(a.threads)
    es, _ = load_graph_split("val_unseen", limit=a.limit)
    env = make_r2r_graph_env("val_unseen", a.batch, episodes=es, schedule="shuffle", seed=0)
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    for _ in range(5):  # warm-up
        td["action"] = td[EXPERT_ACTION]
        _, td = env.step_and_maybe_reset(td)
    for k in env.timings:
        env.timings[k] = 0.0
    t0 = time.perf_counter()
    for _ in range(a.steps):
        td["action"] = policy_action("expert", td, gen)
        _, td = env.step_and_maybe_reset(td)
    dt = time.perf_counter() - t0
    env_rate = a.steps * a.batch / dt
    # the graph backend alone: what one high-level step costs in sim + perception + waypoints + controller
    sim, feat, pred, ctl = env.sim, env.featurizer, env.predictor, env.controller
    idx = torch.arange(a.batch)
    goal = sim.positions.clone()
    t0 = time.perf_counter()
    for _ in range(a.steps):
        feat(sim, idx, None)
        c = pred(sim, idx, None)
        first = c.positions[:, 0]
        ctl.single_step_control(idx, first)
        sim.geodesic_distance(idx, c.positions, goal)
        env.recorder.reset(idx, sim.positions)
    bdt = time.perf_counter() - t0
    print(json.dumps({
        "batch": a.batch, "steps": a.steps, "threads": a.threads, "env_steps_per_s": round(env_rate, 1),
        "backend_steps_per_s": round(a.steps * a.batch / bdt, 1),
        "env_time_share": {k: round(v / dt, 3) for k, v in env.timings.items()}, "load": _load(),
    }, indent=1))


class ExpertPolicy(torch.nn.Module):
    """The expert's action (module level: collector workers unpickle it; one parameter for the weight sync)."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = torch.nn.Linear(1, 1)

    def forward(self, expert_action: torch.Tensor) -> torch.Tensor:
        return expert_action


def _worker_env(batch: int, worker_id: int, num_workers: int):
    torch.set_num_threads(1)
    es, _ = load_graph_split("val_unseen")
    return make_r2r_graph_env("val_unseen", batch, episodes=es, schedule="shuffle", seed=0, worker_id=worker_id,
                              num_workers=num_workers)


def bench_workers(a) -> None:
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.weight_update import SharedMemWeightSyncScheme

    torch.set_num_threads(a.threads)
    pol = TensorDictModule(ExpertPolicy(), in_keys=[EXPERT_ACTION], out_keys=["action"])
    res = {}
    for w in (1, 2):
        kw = [{"batch": a.batch, "worker_id": i, "num_workers": w} for i in range(w)]
        c = Collector([_worker_env] * w, pol, num_collectors=w, sync=True, frames_per_batch=a.frames * w,
                      total_frames=3 * a.frames * w, create_env_kwargs=kw, auto_register_policy_transforms=False,
                      weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
        it = iter(c)
        next(it)  # warm-up batch (numba kernels load, first episodes)
        t0 = time.perf_counter()
        next(it)
        next(it)
        res[w] = 2 * a.frames * w / (time.perf_counter() - t0)
        c.shutdown()
        print(f"{w} worker(s) x B={a.batch}: {res[w]:.0f} steps/s", flush=True)
    print(json.dumps({"batch": a.batch, "frames_per_worker": a.frames, "steps_per_s": res,
                      "ratio_2_vs_1": round(res[2] / res[1], 2), "load": _load()}, indent=1))


def bench_baselines(a) -> None:
    torch.set_num_threads(a.threads)
    es, rep = load_graph_split(a.split, limit=a.limit)
    out = {"split": a.split, "episodes": len(es), "skipped": rep.n_skipped, "load": _load()}
    for name in a.policies.split(","):
        env = make_r2r_graph_env(a.split, a.batch, episodes=es, schedule="sequential", seed=0)
        t0 = time.perf_counter()
        m = run_policy(env, name, len(es))
        m["wall_s"] = round(time.perf_counter() - t0, 1)
        out[name] = {k: round(v, 4) if isinstance(v, float) else v for k, v in m.items()}
        print(name, json.dumps(out[name]), flush=True)
    print(json.dumps(out, indent=1))


def bench_data(a) -> None:
    from etp_rl.data.mp3d_connectivity import load_scan_graph
    from etp_rl.data.r2r_graph import r2r_ce_graph_episodes, r2r_ce_path
    from etp_rl.data.vlnce_files import load_gt
    from etp_rl.envs.mp3d_graph import densify

    eps, rep = r2r_ce_graph_episodes(a.split)
    gt = load_gt(r2r_ce_path(a.split, gt=True))
    diff, refs, gts = [], [], []
    for e in eps:
        g = load_scan_graph(e.scan)
        n = [g.node(v) for v in e.path]
        diff.append(g.dist[n[0], n[-1]] - e.ce_geodesic)
        refs.append(torch.as_tensor(densify(g.floor_pos[n]), dtype=torch.float32))
        gts.append(torch.as_tensor(gt[str(e.episode_id)].locations, dtype=torch.float32))

    def pad(xs):
        L = torch.tensor([len(x) for x in xs])
        P = torch.zeros(len(xs), int(L.max()), 3)
        for i, x in enumerate(xs):
            P[i, : len(x)] = x
        return P, L

    R, RL = pad(gts)
    Q, QL = pad(refs)
    self_ndtw = M.ndtw(R, RL, R, RL)
    graph_ndtw = M.ndtw(Q, QL, R, RL)
    d = np.asarray(diff)
    q = np.percentile(d, [1, 10, 50, 90, 99])
    print(json.dumps({
        "split": a.split, "mapping": rep.summary(),
        "ndtw_gt_vs_itself": {"min": float(self_ndtw.min()), "mean": float(self_ndtw.mean())},
        "ndtw_graph_reference_vs_gt": {"mean": float(graph_ndtw.mean()), "p10": float(graph_ndtw.quantile(0.1)),
                                      "min": float(graph_ndtw.min())},
        "graph_minus_ce_geodesic_m": {"mean": float(d.mean()), "p1": q[0], "p10": q[1], "p50": q[2], "p90": q[3],
                                      "p99": q[4], "abs_mean": float(np.abs(d).mean())},
    }, indent=1, default=float))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("what", choices=["speed", "workers", "baselines", "data"])
    p.add_argument("--split", default="val_unseen")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--limit", type=int, default=None)
    p.add_argument("--frames", type=int, default=3200, help="workers: frames per worker per batch")
    p.add_argument("--policies", default="expert,stop,random,forward,forward_k4")
    p.add_argument("--threads", type=int, default=1, help="torch threads (1 is faster on a shared 2-core box)")
    a = p.parse_args()
    {"speed": bench_speed, "workers": bench_workers, "baselines": bench_baselines, "data": bench_data}[a.what](a)


if __name__ == "__main__":
    main()
