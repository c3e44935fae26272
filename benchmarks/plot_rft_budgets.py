"""GRPO's paired gain over its DAgger start against rollouts, for several ``rft_budget.py`` output folders.

    python benchmarks/plot_rft_budgets.py --runs reference=runs/rft_budget success_only=runs/rft_s8 \\
        --out benchmarks/figures/rft_budget_delta.png

Each folder holds ``seed<S>/eval_sft`` and ``seed<S>/eval_rft_<iteration>`` evaluations (the same episodes). A
point is the mean over all (seed, episode) pairs of the RFT checkpoint minus the DAgger start; the bar is one
standard error of that mean. Rollouts = iterations x ``--group-rollouts`` (4 groups x G = 8 in ``rft_budget.py``).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from etp_rl.compare import load_episodes  # noqa: E402

METRICS = (("success", "ΔSR"), ("spl", "ΔSPL"), ("oracle_success", "ΔOSR"))


def paired_gain(out: Path, sub: str, metric: str) -> tuple[float, float]:
    """Mean and standard error of ``metric`` (``sub`` minus ``eval_sft``) over every (seed, episode) pair."""
    diffs = []
    for seed_dir in sorted(out.glob("seed*")):
        base, run = load_episodes(seed_dir / "eval_sft"), load_episodes(seed_dir / sub)
        if run.keys() != base.keys():
            raise ValueError(f"{seed_dir / sub}: not the same episodes as {seed_dir / 'eval_sft'}")
        diffs += [run[k][metric] - base[k][metric] for k in base]
    d = np.asarray(diffs, dtype=np.float64)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))


def budgets(out: Path) -> list[int]:
    """Iterations with an ``eval_rft_<it>`` evaluation in every seed folder."""
    seeds = sorted(out.glob("seed*"))
    if not seeds:
        raise FileNotFoundError(f"{out}: no seed<S> folders (an rft_budget.py --out folder?)")
    its = [{int(m.group(1)) for p in s.glob("eval_rft_*") if (m := re.fullmatch(r"eval_rft_(\d+)", p.name))}
           for s in seeds]
    return sorted(set.intersection(*its))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, help="NAME=FOLDER (an rft_budget.py --out folder)")
    ap.add_argument("--out", type=Path, required=True, help="figure file (PNG)")
    ap.add_argument("--group-rollouts", type=int, default=32, help="rollouts per GRPO iteration")
    a = ap.parse_args()
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.8 * len(METRICS), 3.2))
    for token in a.runs:
        name, _, folder = token.partition("=")
        out = Path(folder)
        its = budgets(out)
        for ax, (metric, title) in zip(axes, METRICS):
            pts = np.array([paired_gain(out, f"eval_rft_{it}", metric) for it in its])
            x = np.asarray(its) * a.group_rollouts
            ax.errorbar(x, pts[:, 0], yerr=pts[:, 1], marker="o", ms=4, capsize=3, label=name)
            print(f"{name} {metric}: " + ", ".join(f"{xi}: {m:+.3f} ± {s:.3f}" for xi, (m, s) in zip(x, pts)))
    for ax, (_, title) in zip(axes, METRICS):
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("GRPO rollouts")
        ax.set_title(f"{title} vs DAgger (paired, ± s.e.)")
    axes[0].legend(frameon=False)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print("figure:", a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
