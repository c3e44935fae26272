"""EfficientNet-Lite0 view encoder: images/s and the env steps/s it allows, by input size, precision and layout.

    python benchmarks/bench_rgb_encoder.py [--sizes 224 128 96 64] [--threads 1 2] [--batch 32] [--reps 3]
        [--impls eager fused] [--chunks 96] [--device cpu] [--json out.json]

The views are real house renders: ``--batch`` agents at random navigable points of distinct ``house_default``
train houses, one 12-view 64×64 panorama each (what one high-level env step encodes at B = ``--batch``). Each
configuration (input side, fp32/bf16 weights, NCHW/NHWC layout, the package's eager network or the fused one
with batch norm folded in, views per encoder call) is timed as the best of ``--reps`` calls after a warm-up; ``env steps/s`` = images/s / 12, high-level steps (agent decisions) per second as
``bench_env.py`` counts them: the ceiling that perception alone puts on the env.
Agreement: the mean and minimum cosine similarity of each view's 1280-d features against the eager fp32 NCHW
features at the same input side (what bf16 / the layout change) and at 224 (what the smaller side changes).
The fast fixed encoder (``FastRGBEncoder``) is timed on the same views for comparison.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time

import sys
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sim import sampled_sim  # noqa: E402

from etp_rl.perception.base import render_panorama  # noqa: E402
from etp_rl.perception.rgb_encoders import EfficientNetLite0Encoder, FastRGBEncoder  # noqa: E402


def house_views(batch: int, size: int = 64) -> torch.Tensor:
    """[12*batch,3,size,size] uint8: one panorama per agent, distinct train houses of house_default."""
    return render_panorama(sampled_sim(batch, size), torch.arange(batch)).rgb.flatten(0, 1).contiguous()


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_call(fn, x: torch.Tensor, reps: int, device: torch.device) -> tuple[float, torch.Tensor]:
    """(best seconds of ``reps`` calls after one warm-up, the last output)."""
    out = fn(x)
    _sync(device)
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        out = fn(x)
        _sync(device)
        best = min(best, time.perf_counter() - t)
    return best, out


def cosine(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    c = F.cosine_similarity(a.float().cpu(), b.float().cpu(), dim=-1)
    return float(c.mean()), float(c.min())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[224, 128, 96, 64])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--batch", type=int, default=32, help="agents; 12 views each are encoded per call")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--impls", nargs="+", default=["eager", "fused"], choices=["eager", "fused"])
    ap.add_argument("--chunks", type=int, nargs="+", default=[96], help="views per encoder call (env.perception.chunk)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    device = torch.device(a.device)
    views = house_views(a.batch).to(device)
    per_step = views.shape[0]
    print(f"{per_step} views of {tuple(views.shape[1:])} per call ({a.batch} agents x 12); device {device}; "
          f"load {os.getloadavg()[0]:.2f}", flush=True)
    rows, ref = [], {}
    for threads in a.threads:
        torch.set_num_threads(threads)
        fast = FastRGBEncoder().to(device)
        with torch.inference_mode():
            s, _ = time_call(fast, views, a.reps, device)
        rows.append({"encoder": "fast", "threads": threads, "images_per_s": per_step / s,
                     "env_steps_per_s": a.batch / s})
        print(f"threads {threads}  fast encoder: {per_step / s:,.0f} img/s = {a.batch / s:,.0f} env steps/s", flush=True)
        for size, bf16, cl, impl in itertools.product(a.sizes, (False, True), (False, True), a.impls):
            enc = EfficientNetLite0Encoder(input_size=size, bf16=bf16, channels_last=cl, fused=impl == "fused")
            enc = enc.to(device)
            for chunk in a.chunks:
                s, out = time_call(lambda v: torch.cat([enc(c) for c in v.split(chunk)]), views, a.reps, device)
                if not bf16 and not cl and impl == "eager":
                    ref.setdefault(size, out)
                same = cosine(out, ref[size]) if size in ref else (float("nan"),) * 2
                at224 = cosine(out, ref[224]) if 224 in ref else (float("nan"),) * 2
                row = {"encoder": "efficientnet_lite0", "threads": threads, "input_size": size, "bf16": bf16,
                       "channels_last": cl, "impl": impl, "chunk": chunk, "images_per_s": per_step / s,
                       "env_steps_per_s": a.batch / s, "cos_same_size_mean_min": same, "cos_224_mean_min": at224}
                rows.append(row)
                print(f"threads {threads}  {size:>3}²  {'bf16' if bf16 else 'fp32'}  {'NHWC' if cl else 'NCHW'}  "
                      f"{impl:5s} chunk {chunk:>3}: {per_step / s:8,.0f} img/s = {a.batch / s:6.1f} env steps/s   "
                      f"cos vs eager fp32 same size {same[0]:.4f} (min {same[1]:.4f}), vs 224² {at224[0]:.4f} "
                      f"(min {at224[1]:.4f})", flush=True)
    info = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "device": str(device),
            "views_per_call": per_step, "load_after": os.getloadavg(), "rows": rows}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(info, f, indent=2)


if __name__ == "__main__":
    main()
