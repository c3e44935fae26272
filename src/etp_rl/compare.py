"""Paired comparison of evaluation runs on the same episodes: ``python -m etp_rl.compare --runs A=DIR... B=DIR...``.

    python -m etp_rl.compare --metrics success spl \
        --runs pretrain=runs/r2r_v3/seed{0,1,2}/eval_pretrain \
               floor=runs/r2r_v3/seed{0,1,2}/sft_400_min03/eval_shuf_false

Each ``--runs`` entry is ``NAME=DIR [DIR ...]`` (the shell expands the braces into one DIR per seed), where DIR is
a ``stage=eval`` folder with ``episodes.jsonl``. The first entry is the baseline. For each metric the table gives
the mean ± sample std over seeds, and for the other rows the paired difference to the baseline: the mean over all
(seed, episode) pairs ± its standard error (episode sampling only; the seed spread is the ± of the first
column), and the difference per seed. Rows must cover the same episodes, seed by seed. ``--plot FILE.png`` also
draws the paired differences, one panel per metric (± one standard error, and a dot per seed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from etp_rl.runtime import read_jsonl

__all__ = ["load_episodes", "main", "paired_differences", "paired_plot", "paired_table", "parse_runs"]


def load_episodes(run: Path) -> dict[int, dict]:
    """``episode_id -> per-episode metrics`` of one ``stage=eval`` folder."""
    f = run / "episodes.jsonl"
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found: each DIR must be a stage=eval folder with an episodes.jsonl")
    return {int(r["episode_id"]): r for r in read_jsonl(f)}


def parse_runs(tokens: list[str]) -> dict[str, list[Path]]:
    """``["a=d1", "d2", "b=d3", "b=d4"]`` -> ``{"a": [d1, d2], "b": [d3, d4]}``: a repeated NAME= adds a seed (the
    shell expands ``b=x/seed{0,1}`` into ``b=x/seed0 b=x/seed1``)."""
    runs: dict[str, list[Path]] = {}
    name = None
    for tok in tokens:
        if "=" in tok:
            name, _, tok = tok.partition("=")
            runs.setdefault(name, [])
        if name is None:
            raise ValueError(f"{tok!r}: the first --runs token must be NAME=DIR")
        runs[name].append(Path(tok))
    return runs


def _load_checked(runs: dict[str, list[Path]], metrics: list[str]) -> dict[str, list[dict[int, dict]]]:
    """Every run's episodes, per seed; the same seeds and episodes as the first run, with every metric."""
    loaded = {name: [load_episodes(d) for d in dirs] for name, dirs in runs.items()}
    base_name, base = next(iter(loaded.items()))
    for name, seeds in loaded.items():
        if len(seeds) != len(base):
            raise ValueError(f"{name}: {len(seeds)} seeds, the baseline {base_name} has {len(base)}")
        for s, (eps, base_eps) in enumerate(zip(seeds, base)):
            if eps.keys() != base_eps.keys():
                raise ValueError(f"{name}, seed #{s}: not the same episodes as {base_name}")
            first = next(iter(eps.values()), {})
            missing = [m for m in metrics if m not in first]
            if missing:
                have = sorted(k for k in first if k not in ("dataset_index", "episode_id", "scene_id"))
                raise ValueError(f"{name}, seed #{s}: no metric {missing}; the episodes have {have}")
    return loaded


def _diffs(seeds: list[dict[int, dict]], base: list[dict[int, dict]], metric: str) -> list[np.ndarray]:
    """Per seed, the per-episode differences ``run - baseline`` of ``metric``."""
    return [np.array([eps[k][metric] - base_eps[k][metric] for k in base_eps])
            for eps, base_eps in zip(seeds, base)]


def _mean_se(diffs: list[np.ndarray]) -> tuple[float, float]:
    pooled = np.concatenate(diffs)
    return float(pooled.mean()), float(pooled.std(ddof=1) / np.sqrt(len(pooled)))


def _differences(loaded: dict[str, list[dict[int, dict]]], metrics: list[str]) -> dict[str, dict[str, dict]]:
    """The paired differences of every loaded run but the first (see :func:`paired_differences`)."""
    base_name, base = next(iter(loaded.items()))
    out: dict[str, dict[str, dict]] = {}
    for name, seeds in loaded.items():
        if name == base_name:
            continue
        out[name] = {}
        for m in metrics:
            diffs = _diffs(seeds, base, m)
            mean, se = _mean_se(diffs)
            out[name][m] = {"mean": mean, "se": se, "per_seed": [float(d.mean()) for d in diffs]}
    return out


def paired_differences(runs: dict[str, list[Path]], metrics: list[str]) -> dict[str, dict[str, dict]]:
    """``{run: {metric: {"mean", "se", "per_seed"}}}`` for every run but the baseline: the paired difference
    to the first run over all (seed, episode) pairs, its standard error and the mean difference of each seed."""
    return _differences(_load_checked(runs, metrics), metrics)


def _table(loaded: dict[str, list[dict[int, dict]]], deltas: dict[str, dict[str, dict]],
           metrics: list[str]) -> str:
    base_name = next(iter(loaded))
    head = ["run"] + [f"{m} (mean ± std over seeds)" for m in metrics]
    head += [f"Δ{m} vs {base_name} (± s.e.; per seed)" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, seeds in loaded.items():
        cells = [name]
        for m in metrics:
            per_seed = [np.mean([e[m] for e in eps.values()]) for eps in seeds]
            spread = f" ± {np.std(per_seed, ddof=1):.3f}" if len(per_seed) > 1 else ""
            cells.append(f"{np.mean(per_seed):.3f}{spread}")
        for m in metrics:
            if name == base_name:
                cells.append("")
                continue
            d = deltas[name][m]
            per_seed = " / ".join(f"{x:+.3f}" for x in d["per_seed"])
            cells.append(f"{d['mean']:+.3f} ± {d['se']:.3f}; {per_seed}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paired_table(runs: dict[str, list[Path]], metrics: list[str]) -> str:
    """Markdown table of per-seed means and paired differences to the first run."""
    loaded = _load_checked(runs, metrics)
    return _table(loaded, _differences(loaded, metrics), metrics)


def _plot(deltas: dict[str, dict[str, dict]], base_name: str, metrics: list[str], out: Path) -> Path:
    from etp_rl.runtime.plots import plt, save_figure  # noqa: PLC0415  (only for --plot; the Agg backend)

    names = list(deltas)
    y = np.arange(len(names))[::-1]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.4 * len(metrics) + 1.2, 0.45 * len(names) + 1.3),
                             sharey=True, squeeze=False)
    for ax, m in zip(axes[0], metrics):
        for yi, name in zip(y, names):
            d = deltas[name][m]
            ax.errorbar(d["mean"], yi, xerr=d["se"], fmt="o", color="C0", capsize=3, ms=5)
            ax.plot(d["per_seed"], [yi] * len(d["per_seed"]), "|", color="grey", ms=9)
        ax.axvline(0.0, color="grey", lw=0.8)
        ax.set_title(f"Δ{m} vs {base_name}")
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(y, names)
    fig.text(0.99, 0.01, "paired over (seed, episode); bar: ± 1 s.e.; |: a seed", ha="right", va="bottom",
             fontsize=7, color="grey")
    return save_figure(fig, out)


def paired_plot(runs: dict[str, list[Path]], metrics: list[str], out: Path) -> Path:
    """Draw the paired differences to the first run (PNG): one panel per metric, one row per run, the mean ±
    one standard error and a dot per seed."""
    return _plot(paired_differences(runs, metrics), next(iter(runs)), metrics, out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m etp_rl.compare", description=__doc__.split("\n")[0])
    p.add_argument("--runs", nargs="+", required=True, help="NAME=DIR [DIR ...], one DIR per seed; first = baseline")
    p.add_argument("--metrics", nargs="+", default=["success", "spl", "ndtw"])
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="also draw the paired differences to the baseline into this PNG")
    a = p.parse_args(argv)
    try:
        runs = parse_runs(a.runs)
        if a.plot is not None and len(runs) < 2:
            raise ValueError("--plot needs a run beside the baseline")
        loaded = _load_checked(runs, a.metrics)  # read once for the table and the figure
        deltas = _differences(loaded, a.metrics)
        print(_table(loaded, deltas, a.metrics))
        if a.plot is not None:
            print(f"figure: {_plot(deltas, next(iter(runs)), a.metrics, a.plot)}")
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
