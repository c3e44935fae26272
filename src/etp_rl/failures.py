"""Where the episodes of evaluations fail, and how a change moves them: ``python -m etp_rl.failures --runs ...``.

Every episode of a ``stage=eval`` folder (its ``episodes.jsonl``) gets one kind of ``etp_rl.report.failure``
(the same rule as the report pages): ``success``; ``missed_stop`` (passed within 3 m of the goal, stopped
elsewhere); ``stopped_early`` (never within 3 m, and walked less than ``D0 - 3 m``, D0 = the start's geodesic
distance to the goal); ``never_near`` (never within 3 m although it walked far enough: it went elsewhere).

    python -m etp_rl.failures --runs dagger=runs/x/seed{0,1,2}/eval_sft rft=runs/x/seed{0,1,2}/eval_rft

prints the share of each kind per run (mean ± std over seeds) and, for each later run, how the episodes of the
first run moved between kinds (counts summed over seeds, rows = the first run's kind). The first run is the
baseline; runs must cover the same episodes seed by seed (as for ``etp_rl.compare``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from etp_rl.compare import load_episodes, parse_runs
from etp_rl.report.failure import FAILURE_KINDS, failure_kind, start_distance

__all__ = ["OUTCOMES", "outcome", "outcome_shares", "transitions", "failure_table", "main"]

OUTCOMES = tuple(FAILURE_KINDS)


def outcome(row: dict) -> str:
    """The kind of one ``episodes.jsonl`` row; D0 is its ``geodesic_distance`` (``start_distance``)."""
    d0 = start_distance(row)
    if row["success"] < 0.5 and row["oracle_success"] < 0.5 and d0 is None:
        raise ValueError(f"episode {row.get('episode_id')}: no geodesic_distance in its row, so 'stopped_early' "
                         "cannot be told from 'never_near'; evaluate again with this version")
    return failure_kind(row, d0)


def outcome_shares(rows: Sequence[dict]) -> dict[str, float]:
    """Share of episodes per outcome (sums to 1)."""
    kinds = [outcome(r) for r in rows]
    return {k: kinds.count(k) / len(kinds) for k in OUTCOMES}


def transitions(before: dict[int, dict], after: dict[int, dict]) -> np.ndarray:
    """``[4, 4]`` counts: episodes with outcome i in ``before`` and j in ``after`` (same episode ids)."""
    if before.keys() != after.keys():
        raise ValueError(f"the runs cover different episodes ({len(before)} vs {len(after)} ids, "
                         f"{len(before.keys() ^ after.keys())} not shared)")
    m = np.zeros((len(OUTCOMES), len(OUTCOMES)), dtype=int)
    for eid, r in before.items():
        m[OUTCOMES.index(outcome(r)), OUTCOMES.index(outcome(after[eid]))] += 1
    return m


def failure_table(runs: dict[str, list[Path]]) -> str:
    """Markdown: outcome shares per run, then the transition matrix of each run against the first."""
    names = list(runs)
    eps = {n: [load_episodes(d) for d in dirs] for n, dirs in runs.items()}
    counts = {n: len(v) for n, v in eps.items()}
    if len(set(counts.values())) != 1:
        raise ValueError(f"every run needs the same number of folders (seeds); got {counts}")
    lines = ["| run | " + " | ".join(OUTCOMES) + " | episodes × seeds |", "|---" * (len(OUTCOMES) + 2) + "|"]
    for n in names:
        shares = np.array([[outcome_shares(list(e.values()))[k] for k in OUTCOMES] for e in eps[n]])
        sd = shares.std(0, ddof=1) if len(shares) > 1 else np.zeros(len(OUTCOMES))
        cells = [f"{m:.3f} ± {s:.3f}" if len(shares) > 1 else f"{m:.3f}" for m, s in zip(shares.mean(0), sd)]
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {len(eps[n][0])} × {len(eps[n])} |")
    base = names[0]
    for n in names[1:]:
        m = sum(transitions(b, a) for b, a in zip(eps[base], eps[n]))
        lines += ["", f"{base} (rows) -> {n} (columns), episodes summed over seeds:", "",
                  "| | " + " | ".join(OUTCOMES) + " |", "|---" * (len(OUTCOMES) + 1) + "|"]
        lines += [f"| {k} | " + " | ".join(str(int(x)) for x in m[i]) + " |" for i, k in enumerate(OUTCOMES)]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m etp_rl.failures", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, help="NAME=DIR [DIR ...] (one DIR per seed), first = baseline")
    ap.add_argument("--out", type=Path, default=None, help="also write the table to this file")
    a = ap.parse_args(argv)
    try:
        table = failure_table(parse_runs(a.runs))
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(table)
    if a.out:
        a.out.write_text(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
