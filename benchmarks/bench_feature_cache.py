"""The panorama feature cache (``env.perception.feature_cache``): what a hit costs, and how often runs hit.

    python benchmarks/bench_feature_cache.py cost                     # ms per panorama: digest, encoders, a hit
    python benchmarks/bench_feature_cache.py hits runs/x/sft runs/x/rft --every 100

``cost`` times, on one thread, the SHA-256 digest of a 64² panorama (12 RGB-D views), the plain featuriser with
the fast colour features and with EfficientNet-Lite0 (64², bf16, NHWC), and the cached featuriser serving the
same batch again. ``hits`` reads runs trained with the cache on (their ``metrics.jsonl``: ``env/`` and
``eval/feature_cache_hit_rate``) and prints the hit rate over each window of ``--every`` iterations.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from etp_rl.perception import CachedFeaturizer, PanoramaViews, make_featurizer
from etp_rl.perception.feature_cache import panorama_key

ENCODERS = {"fast": {}, "efficientnet_lite0": {"efficientnet_input_size": 64, "efficientnet_bf16": True,
                                               "efficientnet_channels_last": True}}


def _median_ms_per_panorama(fn, k: int, reps: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return sorted(ts)[reps // 2] * 1e3 / k


def cost(k: int = 32, reps: int = 5) -> dict[str, float]:
    """Median ms per panorama over ``reps`` calls on a batch of ``k`` random 64² panoramas."""
    g = torch.Generator().manual_seed(0)
    v = PanoramaViews(torch.randint(0, 256, (k, 12, 3, 64, 64), dtype=torch.uint8, generator=g),
                      torch.rand(k, 12, 1, 64, 64, generator=g) * 10)
    idx = torch.arange(k)
    out = {"SHA-256 digest": _median_ms_per_panorama(
        lambda: [panorama_key(v.rgb[i], v.depth[i]) for i in range(k)], k, reps)}
    for name, kw in ENCODERS.items():
        plain = make_featurizer(name, **kw)
        cached = CachedFeaturizer(make_featurizer(name, **kw), size=10 * k)
        out[f"{name}: encode"] = _median_ms_per_panorama(lambda: plain(None, idx, v), k, reps)
        out[f"{name}: cache hit"] = _median_ms_per_panorama(lambda: cached(None, idx, v), k, reps)
    return out


def hits(run: Path, every: int) -> list[dict[str, float]]:
    """Per window of ``every`` iterations: the train env's hit rate in the window, and the cumulative ones."""
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    rows = [r for r in rows if "env/feature_cache_hit_rate" in r]
    if not rows:
        raise SystemExit(f"{run}: no env/feature_cache_hit_rate in metrics.jsonl (trained without the cache?)")
    out, prev, ev = [], (0.0, 0), None
    for r in rows:
        ev = r.get("eval/feature_cache_hit_rate", ev)
        if (r["iteration"] + 1) % every and r is not rows[-1]:
            continue
        kept = r["env/feature_cache_panoramas"]
        encoded = r.get("env/feature_cache_encoded", kept)  # older logs: kept = encoded while nothing is evicted
        asked = encoded / max(1e-12, 1.0 - r["env/feature_cache_hit_rate"])
        window = 1.0 - (encoded - prev[1]) / max(1e-12, asked - prev[0])
        out.append({"iterations": r["iteration"] + 1, "train: window": window,
                    "train: so far": r["env/feature_cache_hit_rate"], "kept": kept,
                    "asked per iteration": asked / (r["iteration"] + 1), "selection: so far": ev})
        prev = (asked, encoded)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("cost")
    c.add_argument("--k", type=int, default=32, help="panoramas per batch")
    c.add_argument("--reps", type=int, default=5)
    h = sub.add_parser("hits")
    h.add_argument("runs", nargs="+", type=Path, help="sft or rft run folders trained with the cache on")
    h.add_argument("--every", type=int, default=100)
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.cmd == "cost":
        print("| ms per 64² panorama (12 views), one thread | median |\n|---|---|")
        for name, ms in cost(a.k, a.reps).items():
            print(f"| {name} | {ms:.2f} |")
        return
    print("| run | iterations | train hit rate (window) | train (so far) | panoramas kept | asked / iteration "
          "| selection env (so far) |\n|---|---|---|---|---|---|---|")
    for run in a.runs:
        for w in hits(run, a.every):
            sel = "" if w["selection: so far"] is None else f"{w['selection: so far']:.3f}"
            print(f"| {run} | {w['iterations']} | {w['train: window']:.3f} | {w['train: so far']:.3f} | "
                  f"{w['kept']:,} | {w['asked per iteration']:.0f} | {sel} |")


if __name__ == "__main__":
    main()
