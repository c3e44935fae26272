"""Learning-curve PNGs from a metrics log."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_curves"]


def plot_curves(
    rows: Sequence[dict[str, Any]], keys: Sequence[str], path: str | Path, *, x: str = "iteration", title: str = ""
) -> Path:
    """One panel per key in ``keys`` (rows lacking a key are skipped), written to ``path``."""
    keys = [k for k in keys if any(k in r and r[k] is not None for r in rows)]
    n = max(len(keys), 1)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 3.2), squeeze=False)
    for ax, k in zip(axes[0], keys):
        pts = [(r[x], r[k]) for r in rows if r.get(k) is not None and x in r]
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, marker="." if len(xs) < 50 else None)
        ax.set_title(k)
        ax.set_xlabel(x)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
