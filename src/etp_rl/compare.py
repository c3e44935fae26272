"""Paired comparison of evaluation runs on the same episodes: ``python -m etp_rl.compare --runs A=DIR... B=DIR...``.

    python -m etp_rl.compare --metrics success spl \
        --runs pretrain=runs/r2r_v3/seed{0,1,2}/eval_pretrain \
               floor=runs/r2r_v3/seed{0,1,2}/sft_400_min03/eval_shuf_false

Each ``--runs`` entry is ``NAME=DIR [DIR ...]`` (the shell expands the braces into one DIR per seed), where DIR is
a ``stage=eval`` folder with ``episodes.jsonl``. The first entry is the baseline. For each metric the table gives
the mean ± sample std over seeds, and for the other rows the paired difference to the baseline: the mean over all
(seed, episode) pairs ± its standard error (episode sampling only; the seed spread is the ± of the first
column), and the difference per seed. Rows must cover the same episodes, seed by seed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from etp_rl.runtime import read_jsonl

__all__ = ["load_episodes", "main", "paired_table", "parse_runs"]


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


def paired_table(runs: dict[str, list[Path]], metrics: list[str]) -> str:
    """Markdown table of per-seed means and paired differences to the first run."""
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
            diffs = [np.array([eps[k][m] - base_eps[k][m] for k in base_eps]) for eps, base_eps in zip(seeds, base)]
            pooled = np.concatenate(diffs)
            se = pooled.std(ddof=1) / np.sqrt(len(pooled))
            cells.append(f"{pooled.mean():+.3f} ± {se:.3f}; " + " / ".join(f"{d.mean():+.3f}" for d in diffs))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m etp_rl.compare", description=__doc__.split("\n")[0])
    p.add_argument("--runs", nargs="+", required=True, help="NAME=DIR [DIR ...], one DIR per seed; first = baseline")
    p.add_argument("--metrics", nargs="+", default=["success", "spl", "ndtw"])
    a = p.parse_args(argv)
    try:
        print(paired_table(parse_runs(a.runs), a.metrics))
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
