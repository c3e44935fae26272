"""Where one GRPO RFT iteration spends its time, and rollouts/s, for config variants side by side in one process.

Runs the real ``stage=rft`` loop (``etp_rl.stages.rft.run``) for ``--iters`` iterations per variant, variants
interleaved ``--reps`` times, and splits the wall time into:

- ``env``: the env's own step/reset work (``TopoNavEnv.timings``: render, perception, waypoints, map, expert,
  controller);
- ``policy (rollout)``: planner forwards while collecting (no grad);
- ``loss (actor)`` / ``loss (reference)``: planner forwards inside ``GRPOLoss`` with grad (the actor) and
  without (the frozen reference);
- ``rollout bookkeeping``: the rest of the collection (TorchRL's ``env.rollout``, stacking, masks);
- ``backward + step + rest``: the rest of the update (backward, clipping, the optimiser, advantages, logging);
- ``selection eval``: the val_seen evaluations and checkpoints (every ``rft.eval_every`` iterations).

Set-up (env and planner construction, the first numba compilation) is reported apart, once.

    python benchmarks/bench_rft_iteration.py --init-from runs/x/sft --iters 10 --reps 2 \\
        --variant base: --variant cache:model.node_cache=true -- rft=improved rft.num_groups=4

``--planner-passes`` times only the planner's passes over one recorded batch instead (rollout pass with and
without the panorama cache; update pass as G per-rollout calls or one joint call), alternated call by call, which
resolves differences the whole-iteration timing cannot on a loaded machine.

A variant is ``name:override,override,...``; the overrides after ``--`` apply to every variant. The token
``bench.expert=on`` (not a config key) runs the training env with the expert, as the stage did before it
switched the expert off for GRPO's rollouts. Prints one
table (median over repetitions) and writes it as JSON with ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import torch
from hydra import compose, initialize_config_module

import etp_rl.config  # noqa: F401  (registers the structured configs)
import etp_rl.stages.rft as rft_stage
from etp_rl.envs import TopoNavEnv
from etp_rl.models import PrecisionPlanner
from etp_rl.objectives import GRPOLoss
from etp_rl.perception import CachedFeaturizer



class _Clock:
    """Accumulates wall time per part while the stage runs (patched methods add to it)."""

    def __init__(self) -> None:
        self.t: dict[str, float] = defaultdict(float)
        self.in_loss = False

    @contextlib.contextmanager
    def part(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.t[name] += time.perf_counter() - t0


CLOCK = _Clock()


def _patch() -> None:
    fwd, loss_fwd, evaluate = PrecisionPlanner.forward, GRPOLoss.forward, rft_stage.evaluate_and_checkpoint

    def timed_forward(self, obs):
        if CLOCK.in_loss is None:  # inside the selection evaluation (booked there)
            return fwd(self, obs)
        if CLOCK.in_loss:
            name = "loss (actor)" if torch.is_grad_enabled() else "loss (reference)"
        else:
            name = "policy (rollout)"
        with CLOCK.part(name):
            return fwd(self, obs)

    def timed_loss(self, td):
        CLOCK.in_loss = True
        try:
            with CLOCK.part("_loss"):
                return loss_fwd(self, td)
        finally:
            CLOCK.in_loss = False

    def timed_eval(*a, **k):
        CLOCK.in_loss = None  # its planner forwards are part of "selection eval"
        try:
            with CLOCK.part("selection eval"):
                return evaluate(*a, **k)
        finally:
            CLOCK.in_loss = False

    PrecisionPlanner.forward = timed_forward
    GRPOLoss.forward = timed_loss
    rft_stage.evaluate_and_checkpoint = timed_eval
    init = TopoNavEnv.__init__

    def init_and_track(self, *a, **k):
        init(self, *a, **k)
        _ENVS.append(self)

    TopoNavEnv.__init__ = init_and_track


_ENVS: list[TopoNavEnv] = []


def run_variant(overrides: list[str], init_from: str, iters: int) -> dict[str, float]:
    """One ``stage=rft`` run of ``iters`` iterations; seconds per part, per iteration, and rollouts/s."""
    expert_on = "bench.expert=on" in overrides
    overrides = [o for o in overrides if o != "bench.expert=on"]
    build = rft_stage.build_env

    def build_env(*a, **k):
        if expert_on:
            k.pop("expert", None)
        return build(*a, **k)

    rft_stage.build_env = build_env
    try:
        return _run_variant(overrides, init_from, iters)
    finally:
        rft_stage.build_env = build


def _run_variant(overrides: list[str], init_from: str, iters: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as d, initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=[
            "stage=rft", f"init_from={init_from}", f"+run_dir={d}", "num_threads=1", "device=cpu", "logger=[]",
            f"rft.num_iters={iters}", *overrides])
        CLOCK.t.clear()
        _ENVS.clear()
        t0 = time.perf_counter()
        rft_stage.run(cfg)
        wall = time.perf_counter() - t0
        rows = [json.loads(x) for x in (Path(d) / "metrics.jsonl").read_text().splitlines()]
    t = dict(CLOCK.t)
    env_s = sum(_ENVS[0].timings.values())  # the train env (built first); the selection env is inside its part
    eval_s = t.get("selection eval", 0.0)
    collect_s = sum(r["time/collect_s"] for r in rows)
    update_s = sum(r["time/iter_s"] - r["time/collect_s"] for r in rows)
    policy_s = t.get("policy (rollout)", 0.0)
    out = {
        "env": env_s,
        "policy (rollout)": policy_s,
        "rollout bookkeeping": collect_s - env_s - policy_s,  # TorchRL's env.rollout, stacking, masks
        "loss (actor)": t.get("loss (actor)", 0.0),
        "loss (reference)": t.get("loss (reference)", 0.0),
        "backward + step + rest": update_s - t.get("_loss", 0.0),  # backward, clipping, optimiser, advantages, log
        "selection eval": eval_s,
    }
    train_s = collect_s + update_s
    rollouts = iters * cfg.rft.num_groups * cfg.rft.group_size
    env_parts = {f"  env: {k}": v / iters for k, v in _ENVS[0].timings.items()}
    for name, env in zip(("train", "selection"), _ENVS):  # env.perception.feature_cache > 0
        if isinstance(env.featurizer, CachedFeaturizer):
            env_parts[f"  feature cache hit rate ({name} env)"] = env.featurizer.hit_rate
    return {**{k: v / iters for k, v in out.items()}, **env_parts,
            "s/iteration (train: collect + update)": train_s / iters,
            "s/iteration (with selection eval)": (train_s + eval_s) / iters,
            "setup s (once)": wall - train_s - eval_s,
            "rollouts/s (collect)": rollouts / collect_s, "rollouts/s (collect + update)": rollouts / train_s,
            "steps/iteration": statistics.mean(r["train/steps"] for r in rows)}


def planner_passes(init_from: str, overrides: list[str], reps: int) -> dict[str, float]:
    """Median ms of the planner passes of one recorded RFT batch, variants alternated ``reps`` times:
    the rollout pass (one call per step, as collection does) with and without panorama ids (the cache), and the
    update's actor pass with grad (G per-rollout calls or one joint call), with and without panorama ids."""
    from etp_rl.collectors import group_rollout  # noqa: PLC0415
    from etp_rl.envs.contract import NODE_UID  # noqa: PLC0415
    from etp_rl.models import freeze, make_actor  # noqa: PLC0415
    from etp_rl.stages.common import build_env, build_planner, load_planner_weights  # noqa: PLC0415

    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=["stage=rft", "device=cpu", *overrides])
    r = cfg.rft
    G = r.group_size
    env = build_env(cfg, split="train", num_envs=G * r.num_groups, subset=r.train_subset, schedule="shuffle",
                    group_size=G, seed=0, expert={"enabled": False})
    planner = build_planner(cfg, env)
    load_planner_weights(planner, init_from)
    freeze(planner, trainable=list(r.trainable), dropout_in_frozen=r.dropout_in_frozen)
    fast = PrecisionPlanner(planner)
    actor = make_actor(fast, temperature=r.temperature, dropout_in_sampling=r.dropout_in_sampling)
    planner.train()
    batch = group_rollout(env, actor, torch.arange(r.num_groups), group_size=G, max_steps=env.max_steps + 1)
    planner.eval()  # the passes below without dropout, so both variants compute the same thing
    no_uid = batch.exclude(NODE_UID)

    def rollout(b):
        fast.clear_pano_cache()
        fast.clear_text_cache()
        with torch.no_grad():
            for t in range(b.shape[1]):
                fast(b[:, t])

    def update(b, joint):
        for chunk in ([b] if joint else [b[s::G] for s in range(G)]):
            fast(chunk).masked_fill(~chunk["action_mask"], 0).sum().backward()
        planner.zero_grad()

    cases = {"rollout pass, panorama ids (cache)": lambda: rollout(batch),
             "rollout pass, no ids": lambda: rollout(no_uid),
             "update pass, G calls, ids": lambda: update(batch, False),
             "update pass, G calls, no ids": lambda: update(no_uid, False),
             "update pass, joint call, ids": lambda: update(batch, True),
             "update pass, joint call, no ids": lambda: update(no_uid, True)}
    times: dict[str, list[float]] = defaultdict(list)
    for fn in cases.values():
        fn()  # warm-up
    for _ in range(reps):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(1e3 * (time.perf_counter() - t0))
    out = {k: statistics.median(v) for k, v in times.items()}
    out["batch steps (valid)"] = float(batch["collector", "mask"].sum())
    out["batch T"] = float(batch.shape[1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--init-from", required=True, help="an SFT run folder or checkpoint (the RFT start)")
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--variant", action="append", default=None,
                    help="name:override,override (default: one variant 'base' with no extra overrides)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--planner-passes", action="store_true",
                    help="instead: time the planner passes of one recorded batch (variants alternated --reps times)")
    ap.add_argument("overrides", nargs="*", help="config overrides for every variant (after --)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.planner_passes:
        res = planner_passes(a.init_from, a.overrides, a.reps)
        print(f"\n| planner pass, one RFT batch (median ms of {a.reps}) | |\n|---|---|")
        for k, v in res.items():
            print(f"| {k} | {v:.1f} |")
        if a.out:
            a.out.write_text(json.dumps({"overrides": a.overrides, "median": res}, indent=1))
        return
    _patch()
    variants = {}
    for v in a.variant or ["base:"]:
        name, _, ov = v.partition(":")
        variants[name] = [x for x in ov.split(",") if x]
    results: dict[str, list[dict[str, float]]] = defaultdict(list)
    for rep in range(a.reps):
        for name, ov in variants.items():
            r = run_variant([*a.overrides, *ov], a.init_from, a.iters)
            results[name].append(r)
            print(f"rep {rep} {name}: {r['s/iteration (train: collect + update)']:.2f} s/iteration, "
                  f"{r['rollouts/s (collect)']:.1f} rollouts/s collecting", flush=True)
    med = {n: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for n, rs in results.items()}
    keys = list(next(iter(med.values())))
    print("\n| seconds per iteration (median of %d) | %s |" % (a.reps, " | ".join(med)))
    print("|---|" + "---|" * len(med))
    for k in keys:
        print(f"| {k} | " + " | ".join(f"{med[n][k]:.3f}" if med[n][k] < 100 else f"{med[n][k]:.0f}" for n in med)
              + " |")
    if a.out:
        a.out.write_text(json.dumps({"overrides": a.overrides, "variants": variants, "runs": results,
                                     "median": med}, indent=1))


if __name__ == "__main__":
    main()
