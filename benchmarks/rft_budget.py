"""GRPO RFT budget curve on the house world: one long RFT run per seed from its DAgger start, its checkpoints at
several budgets evaluated on every val_unseen episode, paired against the start; plus the failure split.

    python benchmarks/rft_budget.py --seeds 0 1 2 --workers 2 --out runs/rft_budget \\
        --pretrain runs/b/seed{S}/pretrain --iters 400 --eval-at 100 200 400 -- rft.temperature=0.5

Per seed (``{S}`` in ``--pretrain`` is the seed): DAgger (``sft=improved``, 400 iterations, the README recipe)
unless ``<out>/seed<S>/sft`` holds it, then ``stage=rft`` for ``--iters`` iterations keeping every checkpoint,
then ``stage=eval`` (``--eval-episodes``, default -1: the whole split) of the DAgger start, of the RFT
checkpoints at ``--eval-at`` iterations and of the val_seen-selected best, and the shuffled-instruction control
of the best. ``--world env=r2r_graph`` runs every stage on the MP3D graphs instead of the house world. Runs are
resumable: a finished step (its ``metrics.json`` / ``best.pt``) is not redone.

Writes ``<out>/budget.md``: ``etp_rl.compare`` (ΔSR, ΔSPL, ΔnDTW paired against DAgger) and ``etp_rl.failures``
tables, and ``<out>/budget.png``: training reward, sampled success and val_seen greedy SR / SPL against rollouts.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from results_table import _train  # noqa: E402  (benchmarks/ is on sys.path when this script runs)

from etp_rl.compare import paired_table  # noqa: E402
from etp_rl.failures import failure_table  # noqa: E402

SFT = ["sft=improved", "sft.num_iters=400", "sft.num_envs=8", "sft.eval_every=20", "sft.eval_episodes=150",
       "sft.teacher_decay_interval=25", "sft.optim.lr=2e-4"]
RFT = ["rft=improved", "rft.num_groups=4", "rft.eval_episodes=150", "rft.optim.lr=5e-5", "rft.joint_update=true"]


def _eval(d: Path, ckpt: Path, seed: int, world: list[str], *extra: str) -> None:
    """``world``: the every-stage overrides, ``eval.num_episodes`` included."""
    if not (d / "metrics.json").exists():
        _train(["stage=eval", f"init_from={ckpt}", f"seed={seed}", "num_threads=1", *world,
                "eval.num_pictures=0", f"hydra.run.dir={d}", *extra], d / "log.txt")


def run_seed(seed: int, out: Path, pretrain: str, iters: int, eval_every: int, eval_at: list[int],
             rft_extra: list[str], world: list[str], pool: ThreadPoolExecutor) -> None:
    d = out / f"seed{seed}"
    common = ["num_threads=1", f"seed={seed}", *world]
    if not (d / "sft" / "checkpoints" / "best.pt").exists() or not (d / "sft" / "curves.png").exists():
        _train(["stage=sft", f"init_from={pretrain.format(S=seed)}", *common, *SFT, f"hydra.run.dir={d / 'sft'}"],
               d / "sft" / "log.txt")
    evals = [pool.submit(_eval, d / "eval_sft", d / "sft", seed, world)]
    rft = d / "rft"
    if not (rft / "curves.png").exists():
        _train(["stage=rft", f"init_from={d / 'sft'}", *common, *RFT, f"rft.num_iters={iters}",
                f"rft.eval_every={eval_every}", f"keep_checkpoints={iters // eval_every + 1}", *rft_extra,
                f"hydra.run.dir={rft}"], rft / "log.txt")
    for it in eval_at:
        evals.append(pool.submit(_eval, d / f"eval_rft_{it}", rft / "checkpoints" / f"ckpt_{it}.pt", seed, world))
    evals.append(pool.submit(_eval, d / "eval_rft_best", rft, seed, world))
    evals.append(pool.submit(_eval, d / "eval_rft_best_shuffled", rft, seed, world,
                             "eval.shuffle_instructions=true"))
    evals.append(pool.submit(_eval, d / "eval_sft_shuffled", d / "sft", seed, world,
                             "eval.shuffle_instructions=true"))
    for f in evals:
        f.result()


def plot(out: Path, seeds: list[int], group_rollouts: int) -> Path:
    """Training reward, sampled success (per iteration, 10-iteration mean) and val_seen SR / SPL vs rollouts."""
    panels = (("train/reward", "training reward"), ("train/success", "sampled success"),
              ("eval/success", "val_seen SR (greedy)"), ("eval/spl", "val_seen SPL (greedy)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.0))
    for seed in seeds:
        rows = [json.loads(x) for x in (out / f"seed{seed}" / "rft" / "metrics.jsonl").read_text().splitlines()]
        for ax, (key, title) in zip(axes, panels):
            pts = np.array([((r["iteration"] + 1) * group_rollouts, r[key]) for r in rows if key in r])
            if key.startswith("train/"):
                k = 10
                y = np.convolve(pts[:, 1], np.ones(k) / k, mode="valid")
                ax.plot(pts[k - 1:, 0], y, label=f"seed {seed}")
            else:
                ax.plot(pts[:, 0], pts[:, 1], marker="o", ms=3, label=f"seed {seed}")
            ax.set_title(title)
            ax.set_xlabel("rollouts")
    axes[0].legend(frameon=False)
    fig.tight_layout()
    path = out / "budget.png"
    fig.savefig(path, dpi=110)
    return path


def tables(out: Path, seeds: list[int], eval_at: list[int]) -> str:
    def run(sub: str) -> list[Path]:
        return [out / f"seed{s}" / sub for s in seeds]

    curve = {"dagger": run("eval_sft"), **{f"rft_{it}": run(f"eval_rft_{it}") for it in eval_at},
             "rft_best": run("eval_rft_best")}
    shuffled = {name: run(sub) for name, sub in (("dagger", "eval_sft"), ("dagger_shuffled", "eval_sft_shuffled"),
                                                 ("rft_best", "eval_rft_best"),
                                                 ("rft_best_shuffled", "eval_rft_best_shuffled"))}
    cmp = paired_table(curve, ["success", "spl", "ndtw", "oracle_success", "path_length"])
    return (f"## Paired against the DAgger start\n\n{cmp}\n## Failure split\n\n{failure_table(curve)}\n"
            f"## Shuffled instructions\n\n{paired_table(shuffled, ['success', 'spl', 'ndtw'])}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2, help="evaluations at once (seeds train side by side)")
    ap.add_argument("--out", type=Path, default=Path("runs/rft_budget"))
    ap.add_argument("--pretrain", required=True, help="pretraining run folder per seed, {S} = the seed")
    ap.add_argument("--iters", type=int, default=400)
    ap.add_argument("--eval-every", type=int, default=25)
    ap.add_argument("--eval-at", type=int, nargs="+", default=[100, 200, 400])
    ap.add_argument("--world", nargs="*", default=[],
                    help="overrides for every stage, e.g. env=r2r_graph (default: the house world)")
    ap.add_argument("--eval-episodes", type=int, default=-1,
                    help="val_unseen episodes per evaluation (-1: all)")
    ap.add_argument("--collect", action="store_true", help="only write the tables and the figure")
    ap.add_argument("overrides", nargs="*", help="extra stage=rft overrides (after --)")
    a = ap.parse_args()
    world = [*a.world, f"eval.num_episodes={a.eval_episodes}"]  # eval.* is read by stage=eval only
    if not a.collect:
        with ThreadPoolExecutor(a.workers) as evals, ThreadPoolExecutor(len(a.seeds)) as seeds:
            futs = [seeds.submit(run_seed, s, a.out, a.pretrain, a.iters, a.eval_every, a.eval_at, a.overrides,
                                 world, evals) for s in a.seeds]
            for f in futs:
                f.result()
    G = 8 * next(int(o.split("=")[1]) for o in RFT if o.startswith("rft.num_groups="))
    md = tables(a.out, a.seeds, a.eval_at)
    (a.out / "budget.md").write_text(md)
    print(md)
    print("figure:", plot(a.out, a.seeds, G))
    return 0


if __name__ == "__main__":
    sys.exit(main())
