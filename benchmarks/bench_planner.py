"""Planner throughput: batched ``ETPPlanner`` vs a straightforward per-sample implementation (same weights).

Sections (each prints a table; ``--json`` saves everything):

1. ``speed`` / ``memory`` (``speed_bf16``: forward only, both sides on bf16 weights): graphs/s and peak torch allocation of forward (text encode + navigation) and forward+backward, for
   the chosen configs at B in ``--batches``, with 10-40 real nodes and 80-150 real text tokens per sample,
   against a per-sample loop (B=1 calls on unpadded inputs, Python loops over nodes for node features) checked
   equal to the batched logits.
1b. ``bound``: the most any batched implementation could gain over the per-sample loop in fp32 on this core
   (the loop's matmul FLOPs at the measured fp32 matmul peak), at the largest B.
2. ``padding``: text encode (+ one navigation forward) on real R2R val_unseen instruction lengths: padded to 150
   (the reference's ``max_text_len``) vs padded to the batch's longest vs trimmed + packed (the default).
3. ``bf16``: fp32 vs bf16 autocast vs bf16 weights (``bf16_inference`` without grad, ``bf16_training`` with)
   at the issue's anchor shape (B=32, L=80, N=30), with the logit error of each and, for forward+backward,
   the agreement of the parameter gradients with fp32.

Run: ``python benchmarks/bench_planner.py --configs tiny base paper --batches 8 32 --json out.json``.
Timings are the min (and median) over ``--reps`` interleaved runs after one warm-up, with ``torch.set_num_threads(--threads)``.
"""

# ruff: noqa: B023  (the timed closures are called inside the loop iteration that defines them)
from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import statistics
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode

import etp_rl
from etp_rl.envs.contract import (
    ACTION_MASK,
    ATTENTION_MASK,
    DEPTH_FEATS,
    EXPERT_ACTION,
    GHOST_OBS,
    INPUT_IDS,
    NODE_MASK,
    PAIR_DIST,
    POS_FTS,
    RGB_FEATS,
    STEP_IDS,
    TASK_ID,
    VIEW_CAND,
    ObsDims,
    synthetic_observation,
)
from etp_rl.models import TEXT_EMBEDS, ETPPlanner, PlannerConfig, PrecisionPlanner, make_tokenizer, tokenize
from etp_rl.paths import data_root

CONF = Path(etp_rl.__file__).parent / "conf" / "model"


# ----------------------------------------------------------------------------- measurement helpers
def peak_alloc_mib(fn) -> float:
    """Peak of live torch CPU allocations (MiB) during one call, from the profiler's memory events.

    Independent of the machine's load and of glibc's caching (unlike RSS)."""
    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        fn()
    events = sorted((e.start_ns(), e.nbytes()) for e in prof.profiler.kineto_results.events()
                    if e.name() == "[memory]")
    cur = peak = 0
    for _, n in events:
        cur += n
        peak = max(peak, cur)
    return peak / 2**20


def timed(fns: dict, reps: int) -> dict[str, dict[str, float]]:
    """Time several callables *interleaved* (rep 1 of each, rep 2 of each, ...) after one warm-up each, so
    they share the machine's load. Returns {name: {min_ms, median_ms}}. The shared machine is noisy, so
    ``min`` is the headline figure (timeit's advice)."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: {"min_ms": min(v) * 1e3, "median_ms": statistics.median(v) * 1e3} for k, v in times.items()}


def load_cfg(name: str, **kw) -> PlannerConfig:
    d = OmegaConf.to_container(OmegaConf.load(CONF / f"{name}.yaml"))
    d.update(pretrained_text=None, **kw)  # random weights are fine for speed
    return PlannerConfig.from_dict(d)


def make_batch(cfg: PlannerConfig, B: int, seed: int, *, text_len=None, nodes=None, max_text_len=150):
    """Synthetic observations with 10-40 real nodes and 80-150 real tokens (or the given fixed sizes)."""
    g = torch.Generator().manual_seed(seed)
    dims = ObsDims(max_text_len=max_text_len, max_visited=15, max_ghosts=40, max_ghost_obs=4,
                   rgb_dim=cfg.rgb_dim, depth_dim=cfg.depth_dim)
    total = torch.full((B,), nodes) if nodes else torch.randint(10, 41, (B,), generator=g)
    nv = torch.minimum(torch.randint(3, 12, (B,), generator=g), total - 2)
    ng = (total - 1 - nv).clamp(1, dims.max_ghosts)
    tl = torch.full((B,), text_len) if text_len else torch.randint(80, 151, (B,), generator=g)
    return synthetic_observation(B, dims, num_visited=nv, num_ghosts=ng, text_len=tl, generator=g)


# ----------------------------------------------------------------------------- the per-sample baseline
def per_sample_logits(p: ETPPlanner, td) -> torch.Tensor:
    """The same network, written the straightforward way: one sample at a time, no padding, node features
    gathered with Python loops (as in the reference's map code). Returns [B,N] logits like ``ETPPlanner``."""
    B, N = td[NODE_MASK].shape
    Nv = td[RGB_FEATS].shape[1]
    dt = p.pano_encoder.rgb_linear.weight.dtype  # fp32, or bf16 for a bf16 copy of the planner
    type_row = p.text_encoder.view_type_row()
    rows = []
    for b in range(B):
        am = td[ATTENTION_MASK][b]
        L = int(am.sum())
        task = td[TASK_ID][b : b + 1]
        x = p.text_encoder.embeddings(td[INPUT_IDS][b : b + 1, :L], am[None, :L], task)
        for layer in p.text_encoder.layers:
            x = layer(x, None)
        if p.text_encoder.proj is not None:  # a text encoder wider than the planner
            x = p.text_encoder.proj(x)
        nm = td[NODE_MASK][b]
        feats = [x.new_zeros(x.shape[-1])]  # STOP
        toks = {}
        for v in range(Nv):
            if nm[1 + v]:
                t = p.pano_encoder(td[RGB_FEATS][b, v][None].to(dt), td[DEPTH_FEATS][b, v][None].to(dt),
                                   p.view_angles.to(dt), td[VIEW_CAND][b, v][None], type_row)[0]
                toks[v] = t
                feats.append(t.mean(0))
        for gi in range(td[GHOST_OBS].shape[1]):
            if nm[1 + Nv + gi]:
                seen = [toks[int(n)][int(k)] for n, k in td[GHOST_OBS][b, gi].tolist() if n >= 0]
                feats.append(torch.stack(seen).mean(0))
        real = [i for i in range(N) if nm[i]]
        img = torch.stack(feats)[None]
        graph = p.dpft.embed(img, td[STEP_IDS][b, real][None], task, torch.ones(1, len(real), dtype=torch.bool),
                             td[POS_FTS][b, real][None].to(dt))
        pd = td[PAIR_DIST][b][real][:, real].to(dt)
        bias = p.dpft.sprel_linear(pd[..., None]).squeeze(-1)[None, None]
        for layer in p.dpft.layers:
            x, graph = layer(x, graph, None, None, bias)
        refined = p.refine(graph, x, None)
        logit = p.sap_head(torch.cat([graph, refined], -1))[0].float()
        row = logit.new_full((N,), float("-inf"))
        row[real] = logit
        rows.append(row.masked_fill(~td[ACTION_MASK][b], float("-inf")))
    return torch.stack(rows)


def nll(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return torch.nn.functional.cross_entropy(logits, target)


# ----------------------------------------------------------------------------- sections
def bench_speed_bf16(names, batches, reps, reps_paper, check_b=4):
    """Forward only, both sides in bf16 weights: batched ``bf16_inference`` vs the per-sample loop on a bf16
    copy of the same weights (same precision on both sides; their logits agree only to bf16 rounding)."""
    rows = []
    for name in names:
        cfg = load_cfg(name, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False,
                       bf16_inference=True)
        torch.manual_seed(0)
        p = ETPPlanner(cfg).eval()
        fast = PrecisionPlanner(p)  # bf16_inference: the batched side on the cached bf16 weight copy
        p16 = copy.deepcopy(p).to(torch.bfloat16)
        r = reps_paper if name == "paper" else reps
        td = make_batch(cfg, check_b, seed=1)
        with torch.no_grad():
            a, b, c = fast(td), per_sample_logits(p16, td), per_sample_logits(p, td)
        fin = torch.isfinite(a)
        res0 = {"err_bf16_batched_vs_ps": float((a[fin] - b[fin]).abs().max()),
                "err_bf16_batched_vs_fp32": float((a[fin] - c[fin]).abs().max())}
        for B in batches:
            td = make_batch(cfg, B, seed=2 + B)

            def fwd_batched():
                with torch.no_grad():
                    fast(td)

            def fwd_single():
                with torch.no_grad():
                    per_sample_logits(p16, td)

            def fwd_single_fp32():
                with torch.no_grad():
                    per_sample_logits(p, td)

            res = {"config": name, "B": B, "precision": "bf16w", **res0}
            for key, v in timed({"fwd": fwd_batched, "fwd_ps": fwd_single, "fwd_ps_fp32": fwd_single_fp32},
                                r).items():
                res[key + "_ms"], res[key + "_median_ms"] = v["min_ms"], v["median_ms"]
            res["fwd_ratio"] = res["fwd_ps_ms"] / res["fwd_ms"]
            res["fwd_ratio_vs_fp32_ps"] = res["fwd_ps_fp32_ms"] / res["fwd_ms"]
            print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in res.items()}), flush=True)
            rows.append(res)
    return rows


def speed_fns(p: ETPPlanner, td, outs: dict | None = None) -> dict:
    """The four timed calls: batched / per-sample (``_ps``) forward (no grad) and forward+backward (CE to the
    expert action). The forwards leave their logits in ``outs`` under their key."""
    outs = {} if outs is None else outs
    tgt = td[EXPERT_ACTION]
    logits = {"": lambda: p(td), "_ps": lambda: per_sample_logits(p, td)}

    def fwd(sfx):
        def f():
            with torch.no_grad():
                outs["fwd" + sfx] = logits[sfx]()
        return f

    def fwdbwd(sfx):
        def f():
            p.zero_grad(set_to_none=True)
            nll(logits[sfx](), tgt).backward()
        return f

    return {"fwd": fwd(""), "fwd_ps": fwd("_ps"), "fwdbwd": fwdbwd(""), "fwdbwd_ps": fwdbwd("_ps")}


def bench_speed(names, batches, reps, reps_paper, check_b=4, memory_only=False):
    rows = []
    for name in names:
        cfg = load_cfg(name, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False)
        torch.manual_seed(0)
        p = ETPPlanner(cfg).eval()
        r = reps_paper if name == "paper" else reps
        # equality check on a small batch (per-sample is slow at paper size)
        td = make_batch(cfg, check_b, seed=1)
        with torch.no_grad():
            a, b = p(td), per_sample_logits(p, td)
        fin = torch.isfinite(a)
        assert torch.equal(fin, torch.isfinite(b))
        err = float((a[fin] - b[fin]).abs().max())
        assert err < 1e-5, f"{name}: batched vs per-sample logits differ by {err}"
        for B in batches:
            td = make_batch(cfg, B, seed=2 + B)
            outs = {}  # the last logits of each forward, compared after timing (no extra calls)
            res = {"config": name, "B": B, "check_max_abs_err": err}
            fns = speed_fns(p, td, outs)
            if memory_only:
                for key, fn in fns.items():
                    res[key + "_peak_mib"] = peak_alloc_mib(fn)
            else:
                for key, v in timed(fns, r).items():
                    res[key + "_ms"], res[key + "_median_ms"] = v["min_ms"], v["median_ms"]
                    res[key + "_gps"] = B / v["min_ms"] * 1e3
                res["fwd_ratio"] = res["fwd_ps_ms"] / res["fwd_ms"]
                res["fwdbwd_ratio"] = res["fwdbwd_ps_ms"] / res["fwdbwd_ms"]
            # the timed batch itself against the per-sample loop
            fin = torch.isfinite(outs["fwd"])
            assert torch.equal(fin, torch.isfinite(outs["fwd_ps"]))
            res["batch_max_abs_err"] = float((outs["fwd"][fin] - outs["fwd_ps"][fin]).abs().max())
            assert res["batch_max_abs_err"] < 1e-5, f"{name} B={B}: logits differ by {res['batch_max_abs_err']}"
            print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in res.items()}), flush=True)
            rows.append(res)
    return rows


def fp32_matmul_peak_gflops(reps: int = 5) -> float:
    """This core's fp32 matmul rate (GFLOP/s): the best of square and planner-shaped (FFN) sgemms."""
    best = 0.0
    for m, k, n in ((2048, 2048, 2048), (4096, 768, 3072), (4096, 3072, 768)):
        a, b = torch.randn(m, k), torch.randn(k, n)
        ms = timed({"mm": lambda: a @ b}, reps)["mm"]["min_ms"]
        best = max(best, 2 * m * k * n / ms / 1e6)
    return best


def _flops(fn) -> int:
    with FlopCounterMode(display=False) as fc:
        fn()
    return fc.get_total_flops()


def bench_bound(names, B, reps, reps_paper):
    """Upper bound on the batched / per-sample ratio in fp32 on this CPU. Any batched implementation does at
    least the per-sample loop's matmul FLOPs (the loop runs on unpadded text and real nodes only), so it needs at
    least ``flops / peak`` seconds; ``bound = per-sample time / (flops / peak)``. ``FlopCounterMode`` counts
    matmuls only (elementwise work, and the CPU flash-attention kernel, are not counted), which makes the bound
    generous, not tight."""
    peak = fp32_matmul_peak_gflops()
    rows = []
    for name in names:
        cfg = load_cfg(name, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False)
        torch.manual_seed(0)
        p = ETPPlanner(cfg).eval()
        td = make_batch(cfg, B, seed=2 + B)  # the speed section's batch
        fns = speed_fns(p, td)
        res = {"config": name, "B": B, "fp32_peak_gflops": peak}
        for key, f in (("fwd", lambda: p(td)), ("fwd_ps", lambda: per_sample_logits(p, td))):  # grad mode:
            res[key + "_gflop"] = _flops(f) / 1e9  # the flop counter's module tracker needs it
        for key in ("fwdbwd", "fwdbwd_ps"):
            res[key + "_gflop"] = _flops(fns[key]) / 1e9
        for key, v in timed(fns, reps_paper if name == "paper" else reps).items():
            res[key + "_ms"] = v["min_ms"]
            res[key + "_gflops"] = res[key + "_gflop"] / v["min_ms"] * 1e3
        for key in ("fwd", "fwdbwd"):
            res[key + "_ratio"] = res[key + "_ps_ms"] / res[key + "_ms"]
            res[key + "_ratio_bound"] = res[key + "_ps_ms"] / (res[key + "_ps_gflop"] / peak * 1e3)
        print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in res.items()}), flush=True)
        rows.append(res)
    return rows


def r2r_token_batches(B: int, num: int, seed: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    path = data_root() / "r2r" / "R2R_val_unseen.json"
    texts = [t for item in json.loads(path.read_text()) for t in item["instructions"]]
    ids, mask = tokenize(make_tokenizer("minilm"), texts, 150)
    lens = mask.sum(1).float()
    print(f"R2R val_unseen: {len(texts)} instructions, tokens mean {lens.mean():.1f}, median "
          f"{lens.median():.0f}, max {int(lens.max())}, truncated at 150: {(lens >= 150).sum()}", flush=True)
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(num):
        sel = torch.randperm(len(texts), generator=g)[:B]
        out.append((ids[sel], mask[sel]))
    return out, {"num": len(texts), "mean_len": float(lens.mean()), "median_len": float(lens.median())}


def bench_padding(name, B, reps, num_batches=3):
    cfg = load_cfg(name, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False)
    torch.manual_seed(0)
    p = ETPPlanner(cfg).eval()
    batches, stats = r2r_token_batches(B, num_batches, seed=0)
    res = {"config": name, "B": B, **stats, "batch_longest": [int(m.sum(1).max()) for _, m in batches]}
    task = torch.ones(B, dtype=torch.long)
    graph_td = make_batch(cfg, B, seed=5)
    tot = {"text_150": 0.0, "text_trim": 0.0, "text_packed": 0.0, "step_150": 0.0, "step_packed": 0.0}
    for ids, mask in batches:
        def text_150():  # the reference: every instruction padded to 150, every layer runs on the padding
            with torch.no_grad():
                return p.text_encoder(ids, mask, task, packed=False), mask

        def text_trim():  # padded to the batch's longest real length
            with torch.no_grad():
                Lt = int(mask.sum(1).max())
                return p.text_encoder(ids[:, :Lt], mask[:, :Lt], task, packed=False), mask[:, :Lt]

        def text_packed():  # trimmed + packed (the planner's default, ``encode_text``)
            with torch.no_grad():
                return p.encode_text(ids, mask, task)

        def step(enc):
            def f():
                with torch.no_grad():
                    t, m = enc()
                    p.graph_forward(t, m, graph_td)
            return f

        tm = timed({"text_150": text_150, "text_trim": text_trim, "text_packed": text_packed,
                    "step_150": step(text_150), "step_packed": step(text_packed)}, reps)
        for k in tot:
            tot[k] += tm[k]["min_ms"] / 1e3
        with torch.no_grad():
            a, ma = text_packed()
            b, _ = text_150()
        res.setdefault("max_abs_err_packed_vs_150", 0.0)
        res["max_abs_err_packed_vs_150"] = max(res["max_abs_err_packed_vs_150"],
                                               float((a[ma] - b[:, : a.shape[1]][ma]).abs().max()))
    for k, v in tot.items():
        res[k + "_ms"] = v / num_batches * 1e3
    res["text_ratio_trim"] = res["text_150_ms"] / res["text_trim_ms"]
    res["text_ratio_packed"] = res["text_150_ms"] / res["text_packed_ms"]
    res["step_ratio_packed"] = res["step_150_ms"] / res["step_packed_ms"]
    print(json.dumps(res), flush=True)
    return res


def bench_bf16(name, B, reps, L=80, nodes=30):
    cfg = load_cfg(name, dropout=0.0, attn_dropout=0.0, task_drop_prob=0.0, text_cache=False)
    torch.manual_seed(0)
    p = ETPPlanner(cfg).eval()
    fast = PrecisionPlanner(p)  # the precision switches of p.cfg act through the wrapper
    td = make_batch(cfg, B, seed=7, text_len=L, nodes=nodes, max_text_len=L)
    tgt = td[EXPERT_ACTION]
    ids, mask, task = td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID]
    res = {"config": name, "B": B, "L": L, "N": nodes}
    with torch.no_grad():
        text, tmask = p.encode_text(ids, mask, task)
    td_te = td.clone()  # navigation only: the planner's own forward on precomputed (grad-free) text embeddings
    td_te[TEXT_EMBEDS] = text
    td_te[ATTENTION_MASK] = tmask
    grads = {}
    fns = {}
    for prec in ("fp32", "bf16"):
        on = prec == "bf16"

        def enc(on=on):
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=on):
                p.encode_text(ids, mask, task)

        def nav(on=on):
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=on):
                p.graph_forward(text, tmask, td)

        def navbwd(on=on):
            p.zero_grad(set_to_none=True)
            p.cfg.autocast_bf16 = on
            nll(fast(td_te), tgt).backward()
            p.cfg.autocast_bf16 = False

        fns.update({f"text_{prec}": enc, f"nav_fwd_{prec}": nav, f"nav_fwdbwd_{prec}": navbwd})
        navbwd()
        grads[prec] = {n: q.grad.clone() for n, q in p.named_parameters() if q.grad is not None}
        p.cfg.autocast_bf16 = on
        with torch.no_grad():
            res[f"logits_{prec}"] = fast(td)  # full forward (text + navigation) under the config switch
    p.cfg.autocast_bf16 = False
    # bf16 weights (``bf16_inference``): the same module code on a bf16 copy, no autocast. A bf16 deep copy with
    # the path's flag set gives the text / navigation split; the full forward uses the real config switch.
    p16 = copy.deepcopy(p).to(torch.bfloat16)  # the plain planner runs in its weights' dtype
    with torch.no_grad():
        text16, tmask16 = p16.encode_text(ids, mask, task)

    def enc_w():
        with torch.no_grad():
            p16.encode_text(ids, mask, task)

    def nav_w():
        with torch.no_grad():
            p16.graph_forward(text16, tmask16, td)

    def full(ac, w):
        def f():
            p.cfg.autocast_bf16, p.cfg.bf16_inference = ac, w
            with torch.no_grad():
                fast(td)
            p.cfg.autocast_bf16 = p.cfg.bf16_inference = False
        return f

    def navbwd_w():  # ``bf16_training``: differentiable bf16 cast of the weights, fp32 gradients
        p.zero_grad(set_to_none=True)
        fast.invalidate()  # as after an optimizer step: every weight changed, so every one is cast again
        p.cfg.bf16_training = True
        nll(fast(td_te), tgt).backward()
        p.cfg.bf16_training = False

    navbwd_w()
    grads["bf16w"] = {n: q.grad.clone() for n, q in p.named_parameters() if q.grad is not None}
    p.zero_grad(set_to_none=True)
    g32 = torch.cat([g.flatten() for g in grads["fp32"].values()])
    for prec, sfx in (("bf16", ""), ("bf16w", "_w")):
        assert grads[prec].keys() == grads["fp32"].keys()
        g = torch.cat([x.flatten() for x in grads[prec].values()])
        res["grad_cos" + sfx] = float(torch.nn.functional.cosine_similarity(g, g32, dim=0))
        res["grad_rel_err" + sfx] = float((g - g32).norm() / g32.norm())
        # per tensor (the concatenation is dominated by the largest gradients); the attention key biases have a
        # zero gradient in exact arithmetic (softmax is shift-invariant), so tensors with norm < 1e-6 are skipped
        big = [n for n in grads["fp32"] if grads["fp32"][n].norm() >= 1e-6]
        cos = [float(torch.nn.functional.cosine_similarity(grads[prec][n].flatten(), grads["fp32"][n].flatten(), 0))
               for n in big]
        rel = [float((grads[prec][n] - grads["fp32"][n]).norm() / grads["fp32"][n].norm()) for n in big]
        res["grad_cos_per_tensor_min" + sfx] = min(cos)
        res["grad_rel_err_per_tensor_median" + sfx] = statistics.median(rel)
    fns.update({"nav_fwdbwd_bf16w": navbwd_w, "text_bf16w": enc_w, "nav_fwd_bf16w": nav_w,
                "full_fwd_fp32": full(False, False),
                "full_fwd_bf16": full(True, False), "full_fwd_bf16w": full(False, True)})
    p.cfg.bf16_inference = True
    with torch.no_grad():
        res["logits_bf16w"] = fast(td)
    p.cfg.bf16_inference = False
    for k, v in timed(fns, reps).items():
        res[k + "_ms"], res[k + "_median_ms"] = v["min_ms"], v["median_ms"]
    a = res.pop("logits_fp32")
    fin = torch.isfinite(a)
    res["logit_std"] = float(a[fin].std())
    pa = a.softmax(-1)
    for prec in ("bf16", "bf16w"):
        b = res.pop(f"logits_{prec}")
        sfx = "" if prec == "bf16" else "_w"
        pb = b.softmax(-1)
        res["logit_max_abs_err" + sfx] = float((a[fin] - b[fin]).abs().max())
        res["prob_max_abs_err" + sfx] = float((pa - pb).abs().max())
        res["argmax_agree" + sfx] = float((a.argmax(-1) == b.argmax(-1)).float().mean())
        kl = (pa * (pa.clamp_min(1e-30).log() - pb.clamp_min(1e-30).log())).sum(-1)
        res["kl_fp32_bf16_mean" + sfx] = float(kl.mean())
    for key in ("text", "nav_fwd", "nav_fwdbwd", "full_fwd"):
        res[f"{key}_ratio"] = res[f"{key}_fp32_ms"] / res[f"{key}_bf16_ms"]
    for key in ("text", "nav_fwd", "nav_fwdbwd", "full_fwd"):
        res[f"{key}_ratio_w"] = res[f"{key}_fp32_ms"] / res[f"{key}_bf16w_ms"]
    print(json.dumps(res), flush=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", nargs="+", default=["tiny", "base", "paper"])
    ap.add_argument("--batches", nargs="+", type=int, default=[8, 32])
    ap.add_argument("--sections", nargs="+", default=["speed", "memory", "padding", "bf16"])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--reps-paper", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--padding-config", default="paper")
    ap.add_argument("--bf16-config", default="paper")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--keep-freed-memory", action="store_true",
                    help="runtime.keep_freed_cpu_memory() first (glibc keeps large freed blocks: no page faults)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.keep_freed_memory:
        from etp_rl.runtime import keep_freed_cpu_memory

        assert keep_freed_cpu_memory(), "mallopt refused"
    out = {"machine": {"cpu": platform.processor() or platform.machine(), "threads": args.threads,
                       "load_avg_start": os.getloadavg(), "torch": torch.__version__,
                       "keep_freed_memory": args.keep_freed_memory,
                       "malloc_env": {k: v for k, v in os.environ.items() if k.startswith("MALLOC_")}}}
    t0 = time.time()
    if "speed" in args.sections:
        out["speed"] = bench_speed(args.configs, args.batches, args.reps, args.reps_paper)
    if "bound" in args.sections:
        out["bound"] = bench_bound(args.configs, max(args.batches), args.reps, args.reps_paper)
    if "speed_bf16" in args.sections:
        out["speed_bf16"] = bench_speed_bf16(args.configs, args.batches, args.reps, args.reps_paper)
    if "memory" in args.sections:
        out["memory"] = bench_speed(args.configs, args.batches, 0, 0, memory_only=True)
    if "padding" in args.sections:
        r = args.reps_paper if args.padding_config == "paper" else args.reps
        out["padding"] = bench_padding(args.padding_config, 32, r)
    if "bf16" in args.sections:
        r = args.reps_paper if args.bf16_config == "paper" else args.reps
        out["bf16"] = [bench_bf16(args.bf16_config, B, r) for B in args.batches]
    out["machine"]["load_avg_end"] = os.getloadavg()
    out["machine"]["wall_s"] = time.time() - t0
    print(json.dumps(out["machine"]))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
