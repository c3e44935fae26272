"""Planner forward+backward on the learner device against one CPU thread, in graphs/s (fp32 and bf16 autocast).

    python benchmarks/bench_planner_device.py --config paper --batch 32 --text-len 80 --nodes 30 --device cuda

The same weights and synthetic batch (``bench_planner.make_batch``: B graphs of N real nodes, L real tokens) on
``--device`` and on the CPU with ``torch.set_num_threads(1)``; one warm-up, then the min over ``--reps`` runs of
one forward + cross-entropy + backward. bf16 is ``torch.autocast(device, bfloat16)`` (``model.autocast_bf16``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_planner import load_cfg, make_batch, nll  # noqa: E402

from etp_rl.envs.contract import EXPERT_ACTION  # noqa: E402
from etp_rl.models import ETPPlanner  # noqa: E402
from etp_rl.runtime.device import resolve_device  # noqa: E402


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def graphs_per_s(p: ETPPlanner, td, device: torch.device, bf16: bool, reps: int) -> float:
    td = td.to(device)
    p = p.to(device)
    tgt = td[EXPERT_ACTION]

    def step():
        p.zero_grad(set_to_none=True)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            loss = nll(p(td.clone()), tgt)
        loss.backward()

    step()
    _sync(device)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        step()
        _sync(device)
        best = min(best, time.perf_counter() - t0)
    return td.shape[0] / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--text-len", type=int, default=80)
    ap.add_argument("--nodes", type=int, default=30)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--cpu-reps", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    device = resolve_device(a.device)
    cfg = load_cfg(a.config, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False)
    torch.manual_seed(0)
    p = ETPPlanner(cfg).train()
    td = make_batch(cfg, a.batch, seed=7, text_len=a.text_len, nodes=a.nodes, max_text_len=a.text_len)
    out = {"config": a.config, "B": a.batch, "L": a.text_len, "N": a.nodes, "device": str(device),
           "device_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
           "torch": torch.__version__}
    for prec in ("fp32", "bf16"):
        out[f"{device.type}_{prec}_graphs_per_s"] = graphs_per_s(p, td, device, prec == "bf16", a.reps)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    for prec in ("fp32", "bf16"):
        out[f"cpu1_{prec}_graphs_per_s"] = graphs_per_s(p, td, torch.device("cpu"), prec == "bf16", a.cpu_reps)
    torch.set_num_threads(threads)
    for prec in ("fp32", "bf16"):
        out[f"speedup_{prec}"] = out[f"{device.type}_{prec}_graphs_per_s"] / out[f"cpu1_{prec}_graphs_per_s"]
    print(json.dumps(out, indent=2))
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
