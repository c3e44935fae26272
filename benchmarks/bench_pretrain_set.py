"""Build and read a 100k-trajectory pretraining set; report peak resident memory (target: < 2 GB).

Sources are streamed synthetic episodes (R2R-like 20-40 words, RxR-like 60-120 words, six augmented
annotations per trajectory at ~48 words), tokenised with the real bert-base-uncased tokenizer in batches,
mixed 2:1:1 (r2r : gemini : rxr) with task ids 1, 3, 2. Peak RSS is VmHWM from /proc/self/status (the whole
process: Python, torch, transformers, the tokenizer, and the memory-mapped pages that were touched).

    python benchmarks/bench_pretrain_set.py --n 100000 --out /tmp/pretrain_bench
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from etp_rl.data.episode import Goal, Instruction, VLNEpisode
from etp_rl.data.pretrain import PretrainSet, SourceSpec, build_pretrain_set, episode_records

ROOMS = ["bedroom", "bathroom", "kitchen", "hallway", "living room", "dining room", "office", "laundry room"]
OBJS = ["door", "table", "bed", "chair", "couch", "sink", "fireplace", "rug", "counter", "desk", "mirror", "plant"]
MOVES = ["turn left", "turn right", "walk straight", "go past the", "stop near the", "exit the", "enter the"]


def rss_mb(field: str = "VmHWM") -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def episodes(name: str, n: int, words: tuple[int, int], seed: int):
    def gen():
        rng = np.random.default_rng(seed)
        for i in range(n):
            k = int(rng.integers(*words))
            toks = []
            while len(toks) < k:
                toks += [MOVES[rng.integers(len(MOVES))], OBJS[rng.integers(len(OBJS))], "in the",
                         ROOMS[rng.integers(len(ROOMS))] + ","]
            m = int(rng.integers(4, 8))
            path = tuple(tuple(float(x) for x in p) for p in rng.normal(size=(m, 3)) * 3)
            yield VLNEpisode(episode_id=i, trajectory_id=i // 6 if name == "gemini" else i,
                             scene_id=f"house_{i % 600:04d}", start_position=path[0],
                             start_rotation=(0.0, 0.0, 0.0, 1.0), instruction=Instruction(" ".join(toks[:k])),
                             goals=(Goal(path[-1]),), reference_path=path)
    return gen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--shard-size", type=int, default=16384)
    ap.add_argument("--out", default="/tmp/etp_rl_pretrain_bench")
    args = ap.parse_args()
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    from etp_rl.data.r2r_graph import tokenize

    tok = lambda texts: tokenize(texts, max_len=200)  # noqa: E731  (RxR-length instructions kept whole)
    tok(["warm up"])
    rss0 = rss_mb("VmRSS")

    def src(name, task, ratio, words, seed):
        gen = episodes(name, args.n, words, seed)
        return SourceSpec(name, task, ratio, lambda: episode_records(gen(), source=name, tokenize=tok))

    t0 = time.perf_counter()
    build_pretrain_set([src("r2r", 1, 2.0, (20, 40), 0), src("gemini", 3, 1.0, (40, 56), 1),
                        src("rxr", 2, 1.0, (60, 120), 2)], out, total=args.n, shard_size=args.shard_size)
    t_build = time.perf_counter() - t0
    rss_build = rss_mb()
    disk = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())

    ds = PretrainSet(out)
    t0 = time.perf_counter()
    n_tok = sum(len(r.tokens) for r in ds)
    t_stream = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(ds), 10_000)
    t0 = time.perf_counter()
    for i in idx:
        ds[int(i)]
    t_rand = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in range(0, 64 * 200, 64):
        ds.batch(idx[s % 9000 : s % 9000 + 64], max_len=80)
    t_batch = time.perf_counter() - t0
    res = {
        "records": len(ds), "shards": len(ds.shards), "tokens": int(n_tok), "disk_mb": round(disk / 2**20, 1),
        "bytes_per_record": round(disk / len(ds), 1),
        "build_s": round(t_build, 1), "build_records_per_s": round(args.n / t_build),
        "stream_read_s": round(t_stream, 2), "stream_records_per_s": round(len(ds) / t_stream),
        "random_access_us": round(1e6 * t_rand / len(idx), 1), "batch64_ms": round(1e3 * t_batch / 200, 2),
        "rss_before_build_mb": round(rss0), "peak_rss_after_build_mb": round(rss_build),
        "peak_rss_after_read_mb": round(rss_mb()), "task_counts": np.bincount(ds.task_ids()).tolist(),
        "cpus": os.cpu_count(), "loadavg": os.getloadavg()[0],
    }
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
