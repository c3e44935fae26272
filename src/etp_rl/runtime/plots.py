"""Learning-curve PNGs from a metrics log."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_curves", "save_figure"]


def plot_curves(
    rows: Sequence[dict[str, Any]], keys: Sequence[str | Sequence[str]], path: str | Path, *, x: str = "iteration",
    title: str = "",
) -> Path:
    """One panel per entry of ``keys``, written to ``path``. An entry is a key, or a tuple of keys drawn on one
    shared axis with a legend (curves meant to be compared); keys no row has are skipped."""
    present = lambda k: any(k in r and r[k] is not None for r in rows)  # noqa: E731
    panels = [[k for k in ([e] if isinstance(e, str) else e) if present(k)] for e in keys]
    panels = [p for p in panels if p]
    n = max(len(panels), 1)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 3.2), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for k in panel:
            pts = [(r[x], r[k]) for r in rows if r.get(k) is not None and x in r]
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, marker="." if len(xs) < 50 else None, label=k)
        ax.set_title(" vs ".join(panel) if len(panel) > 1 else panel[0])
        if len(panel) > 1:
            ax.legend(fontsize=7)
        ax.set_xlabel(x)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=100)


def save_figure(fig: plt.Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Lay out, write (parent folders created) and close ``fig``; returns the path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
