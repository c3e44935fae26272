"""Overlay the selection-split curves of several DAgger SFT runs (one panel per metric).

    python benchmarks/plot_dagger_runs.py --runs sample=runs/x/sft argmax=runs/x/sft_argmax \
        --out benchmarks/figures/dagger_student_action.png

Reads each run's ``metrics.jsonl`` (the ``eval/*`` rows are the greedy evaluations on ``sft.eval_split``) and
draws SR, SPL, OSR and path length against the iteration, with the teacher ratio p on the last panel.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = (("eval/success", "SR"), ("eval/spl", "SPL"), ("eval/oracle_success", "OSR"),
          ("eval/path_length", "path length (m)"), ("train/teacher_ratio", "teacher ratio p"))


def load_rows(run: Path) -> list[dict]:
    f = run / "metrics.jsonl"
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found: --runs takes NAME=RUN_DIR with a metrics.jsonl")
    return [json.loads(line) for line in f.read_text().splitlines() if line.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", nargs="+", required=True, help="NAME=RUN_DIR pairs")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--title", default="DAgger SFT, selection split (greedy evaluation)")
    a = p.parse_args()
    fig, axes = plt.subplots(1, len(PANELS), figsize=(3.2 * len(PANELS), 3.0))
    for spec in a.runs:
        name, _, run = spec.rpartition("=")
        rows = load_rows(Path(run))
        for ax, (key, label) in zip(axes, PANELS):
            pts = [(r["iteration"] + 1, r[key]) for r in rows if key in r]
            ax.plot(*zip(*pts), marker="o" if key.startswith("eval/") else None, ms=3, label=name)
            ax.set_title(label)
            ax.set_xlabel("iteration")
    handles, labels = axes[0].get_legend_handles_labels()
    ncol = min(len(labels), 5)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    fig.suptitle(a.title)
    fig.tight_layout(rect=(0, 0.08 * -(-len(labels) // ncol), 1, 1))  # room for the legend rows below
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
