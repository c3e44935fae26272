"""FastDTW cost of a batch of episode pairs: the old per-pair pure-Python path vs the batched numba kernel.

Inputs as at episode end in TopoNavEnv: B pairs of 0.25 m-step random walks (a path and a reference), lengths
drawn uniformly in [min_len, max_len]. Timed, single-threaded, median of repeats after a warm-up (numba compile):

* ``old``: the per-pair pure-Python port that ``metrics._fast_dtw`` looped over up to commit 2d82425 (loaded
  from git history, ``git show 2d82425:src/etp_rl/_fastdtw.py``, so nothing of it is kept in the package);
* ``package``: the ``fastdtw`` 0.3.4 package per pair (the reference; fewer repeats, it is slow);
* ``kernel``: ``etp_rl._fastdtw.fastdtw_cost_batch``, one numba call for the batch;
* ``dtw_distance``: ``metrics.dtw_distance(dtw="fastdtw")`` on torch tensors (the kernel plus its torch glue).

All four costs are checked equal (``==``) before timing.

    OMP_NUM_THREADS=1 python benchmarks/bench_fastdtw.py [--batch 32 --min-len 20 --max-len 80 --repeats 30]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import tempfile
import time
import types
from pathlib import Path

import numpy as np
import torch
from fastdtw import fastdtw

from etp_rl import metrics
from etp_rl._fastdtw import fastdtw_cost_batch

OLD_REV = "2d82425"  # the last commit with the per-pair pure-Python FastDTW


def _old_module(tmp: Path) -> types.ModuleType:
    """The pure-Python ``_fastdtw`` of commit ``OLD_REV``, imported from a copy of that version (needs git)."""
    repo = Path(__file__).resolve().parents[1]
    path = tmp / "old_fastdtw.py"
    path.write_text(subprocess.run(["git", "show", f"{OLD_REV}:src/etp_rl/_fastdtw.py"], cwd=repo, check=True,
                                   capture_output=True, text=True).stdout)
    spec = importlib.util.spec_from_file_location("old_fastdtw", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _walks(rng: np.random.Generator, batch: int, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
    """Padded [B, hi, 3] 0.25 m-step walks on the floor plane (smoothly turning headings) and their lengths."""
    lengths = rng.integers(lo, hi + 1, size=batch)
    yaw = np.cumsum(rng.normal(scale=0.4, size=(batch, hi)), 1) + rng.uniform(0, 2 * np.pi, size=(batch, 1))
    steps = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], -1) * 0.25
    start = rng.uniform(-10, 10, size=(batch, 1, 3)) * np.array([1.0, 0.0, 1.0])
    return start + np.cumsum(steps, 1), lengths


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--min-len", type=int, default=20)
    ap.add_argument("--max-len", type=int, default=80)
    ap.add_argument("--radius", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(args.seed)
    q, lq = _walks(rng, args.batch, args.min_len, args.max_len)
    r, lr = _walks(rng, args.batch, args.min_len, args.max_len)
    qt, lqt, rt, lrt = (torch.from_numpy(a) for a in (q, lq, r, lr))
    with tempfile.TemporaryDirectory() as tmp:
        old = _old_module(Path(tmp))
    rad = args.radius

    def run_old() -> np.ndarray:  # what metrics._fast_dtw did: a Python loop over the pairs
        return np.array([old.fastdtw_cost(q[b, :a], r[b, :c], rad) for b, (a, c) in enumerate(zip(lq, lr))])

    def run_package() -> np.ndarray:
        return np.array([fastdtw(q[b, :a], r[b, :c], radius=rad, dist=2)[0] for b, (a, c) in enumerate(zip(lq, lr))])

    def run_kernel() -> np.ndarray:
        return fastdtw_cost_batch(q, lq, r, lr, rad)

    def run_metrics() -> torch.Tensor:
        return metrics.dtw_distance(qt, lqt, rt, lrt, radius=rad, dedup=False)

    want = run_package()  # also the warm-up: the first kernel call below compiles (or loads the numba cache)
    assert (run_old() == want).all() and (run_kernel() == want).all() and (run_metrics().numpy() == want).all()
    print(f"B={args.batch} pairs, lengths {args.min_len}-{args.max_len} (mean path {lq.mean():.1f}, "
          f"ref {lr.mean():.1f}), radius {rad}; costs equal (==) across the four; torch threads "
          f"{torch.get_num_threads()}")
    res = {
        "old": _median_ms(run_old, args.repeats),
        "package": _median_ms(run_package, max(3, args.repeats // 10)),
        "kernel": _median_ms(run_kernel, 10 * args.repeats),
        "dtw_distance": _median_ms(run_metrics, 10 * args.repeats),
    }
    for name, ms in res.items():
        print(f"  {name:<13s} {ms:9.3f} ms / batch   ({res['old'] / ms:6.1f}x vs old)")


if __name__ == "__main__":
    main()
