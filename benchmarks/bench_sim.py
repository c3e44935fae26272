"""HouseSim speed: low-level steps/s and 12-view RGB-D panoramas/s at B = 1, 8, 32, for two resolutions, with
the time split between ray casting and shading.

    python benchmarks/bench_sim.py [--threads 1] [--sizes 64 128] [--batches 1 8 32] [--reps 5]
        [--renderers torch numba] [--json out.json]

Agents are spread over distinct train houses of ``house_default`` at random navigable points; each figure is
the best of ``--reps`` timed repeats after a warm-up (the machine is shared, so the best repeat is the least
disturbed one; the load average is printed with the figures). Panoramas also report CPU time (process time),
which contention inflates far less than wall time. With several ``--renderers`` each (size, batch) is timed
with each renderer in turn, same process, same agents (side by side).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import torch

from etp_rl.sim.base import SimSettings
from etp_rl.sim.house import HouseSim


def sampled_sim(batch: int, size: int, renderer: str = "numba") -> HouseSim:
    """``batch`` agents at random navigable points of distinct ``house_default`` train houses."""
    sim = HouseSim("house_default", batch_size=batch, settings=SimSettings(image_size=size), renderer=renderer)
    sids = [sim.world.scene_ids("train")[k % 16] for k in range(batch)]
    pos = torch.cat([sim.sample_navigable_points(s, 1, seed=k) for k, s in enumerate(sids)])
    sim.reset(sids, pos, torch.rand(batch, generator=torch.Generator().manual_seed(0)) * 6.283)
    return sim


def bench_steps(batch: int, reps: int, n: int = 50) -> float:
    sim = sampled_sim(batch, 16)
    idx = torch.arange(batch)
    g = torch.Generator().manual_seed(0)
    acts = torch.multinomial(torch.tensor([0.0, 0.6, 0.2, 0.2]), n * batch, replacement=True, generator=g).view(n, batch)
    best = float("inf")
    for _ in range(reps + 1):
        t = time.perf_counter()
        for a in acts:
            sim.step(idx, a)
        best = min(best, time.perf_counter() - t)
    return n * batch / best


def bench_panorama(batch: int, size: int, reps: int, renderer: str = "numba") -> dict:
    sim = sampled_sim(batch, size, renderer)
    idx = torch.arange(batch)
    sim.panorama(idx)
    best, split, cpu_best = float("inf"), {}, float("inf")
    for _ in range(reps):
        tm: dict[str, float] = {}
        t, c = time.perf_counter(), time.process_time()
        sim.panorama(idx, timings=tm)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        cpu_best = min(cpu_best, dc)
        if dt < best:
            best, split = dt, tm
    return {"panoramas_per_s": batch / best, "ms_per_call": 1e3 * best, "cast_ms": 1e3 * split["cast"],
            "shade_ms": 1e3 * split["shade"], "cpu_ms_per_call": 1e3 * cpu_best,
            "panoramas_per_cpu_s": batch / cpu_best}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 32])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--renderers", nargs="+", default=["torch", "numba"], choices=["torch", "numba"])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    info = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "affinity": len(os.sched_getaffinity(0)), "torch_threads": torch.get_num_threads(),
            "load_before": os.getloadavg()}
    print(f"# machine: {info}")
    rows = []
    for b in args.batches:
        sps = bench_steps(b, args.reps)
        rows.append({"what": "steps", "batch": b, "steps_per_s": sps})
        print(f"steps     B={b:3d}: {sps:10.0f} agent-steps/s")
    for size in args.sizes:
        for b in args.batches:
            for ren in args.renderers:
                r = bench_panorama(b, size, args.reps, ren)
                rows.append({"what": "panorama", "renderer": ren, "batch": b, "size": size, **r})
                print(f"panorama {ren:5s} B={b:3d} {size}x{size}: {r['panoramas_per_s']:8.0f} pano/s  "
                      f"({r['ms_per_call']:.1f} ms/call: cast {r['cast_ms']:.1f} ms, shade {r['shade_ms']:.1f} ms; "
                      f"CPU {r['cpu_ms_per_call']:.1f} ms = {r['panoramas_per_cpu_s']:.0f} pano per CPU-second)",
                      flush=True)
    info["load_after"] = os.getloadavg()
    print(f"# load average before {info['load_before']}, after {info['load_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"info": info, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
