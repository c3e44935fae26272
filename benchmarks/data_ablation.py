"""The paper's data-composition ablation on the house world: R2R, R2R+P, R2R+G, R2R+P+G, R2R+P+G+RxR.

    OMP_NUM_THREADS=1 python benchmarks/data_ablation.py --out runs/data_ablation --trajectories 300 --steps 500

1. **Sources** (episode files over the world's TRAIN houses, written under ``<out>/sources``; train episodes are
   shuffled once with ``--data-seed`` and split into disjoint path pools):
   * ``r2r``: the world's own R2R-style train episodes (concise speaker), task 1 -- pool A;
   * ``g``: the annotation pipeline (``etp_rl.stages.annotate``, offline local annotator) over pool B, task 3;
     one of the six instructions per path (instruction ``j mod 6`` for the j-th kept path);
   * ``p``: the Prevalent-like hallucinating speaker (``etp_rl.stages.reinstruct``) over the SAME pool-B paths the
     pipeline kept (the paper's G re-annotates Prevalent's paths), task 3;
   * ``rxr``: the world's RxR-style train episodes (RxR-like speaker, reference-path expert), task 2.
2. **Pretraining**: every mixture is ``etp_rl.stages.pretrain.run`` on a composed Hydra config with the same
   step budget, batch size, seed and number of trajectories (``--trajectories``, equal shares per source), tiny
   model, 1 thread; the checkpoint is selected on SAP + MLM accuracy over ``--select`` val_seen episodes.
3. **Score**: the selected checkpoint (``best.pt``) is scored by ``etp_rl.stages.pretrain.validate`` on the expert
   steps of ``--report`` R2R-style **val_unseen** episodes (random, fixed; unseen houses): SAP and MLM accuracy.

Writes ``<out>/results.json``, ``<out>/results.md`` and ``<out>/annotation_stats.{json,md}``; finished runs are
skipped on a re-run (delete ``<out>/runs`` to retrain).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from hydra import compose, initialize_config_module  # noqa: E402

import etp_rl.config  # noqa: E402,F401  (registers the typed schemas)
from etp_rl.config.pretrain import PretrainSource  # noqa: E402
from etp_rl.data.vlnce_files import load_episodes, save_episodes  # noqa: E402
from etp_rl.paths import envs_root  # noqa: E402

MIXTURES = {
    "R2R": ("r2r",),
    "R2R+P": ("r2r", "p"),
    "R2R+G": ("r2r", "g"),
    "R2R+P+G": ("r2r", "p", "g"),
    "R2R+P+G+RxR": ("r2r", "p", "g", "rxr"),
}
TASK = {"r2r": 1, "p": 3, "g": 3, "rxr": 2}
log = logging.getLogger("data_ablation")


def shares(total: int, k: int) -> list[int]:
    """Equal integer shares of ``total`` trajectories over ``k`` sources (the first get the remainder)."""
    return [total // k + (1 if i < total % k else 0) for i in range(k)]


def prepare_sources(world: str, out: Path, *, trajectories: int, annotate: int, report: int, seed: int) -> dict:
    """Write the four source files, the annotation statistics and the val_unseen report file; returns paths."""
    from etp_rl.data.annotate import make_client  # noqa: PLC0415
    from etp_rl.sim.house import HouseSim  # noqa: PLC0415
    from etp_rl.stages.annotate import annotate_house  # noqa: PLC0415
    from etp_rl.stages.reinstruct import make_speaker, reinstruct  # noqa: PLC0415

    src = out / "sources"
    files = {s: src / f"{s}.json.gz" for s in TASK} | {"val_unseen": src / "val_unseen_report.json.gz"}
    if all(f.is_file() for f in files.values()):
        return files
    src.mkdir(parents=True, exist_ok=True)
    root = envs_root() / world
    train = load_episodes(root / "r2r" / "train" / "train.json.gz").episodes
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(train))
    if trajectories + annotate > len(train):
        raise ValueError(f"{world}: {len(train)} train episodes < {trajectories} (r2r) + {annotate} (pool for P/G)")
    save_episodes(files["r2r"], [train[i] for i in perm[:trajectories]])
    pool = [train[i] for i in perm[trajectories:trajectories + annotate]]
    save_episodes(src / "pool_b.json.gz", pool)
    # G: the annotation pipeline (offline local annotator) on pool B, timed; its statistics are item 2 of issue 9
    sim = HouseSim(world)
    t0 = time.perf_counter()
    stats = annotate_house(pool, sim, make_client("local", seed=seed, cache_path=out / "annotate" / "cache.sqlite"),
                           out / "annotate")
    stats["seconds"] = round(time.perf_counter() - t0, 1)
    stats["command"] = "annotate_house(pool B, local annotator) from benchmarks/data_ablation.py"
    (out / "annotation_stats.json").write_text(json.dumps(stats, indent=1))
    g_all = load_episodes(out / "annotate" / "episodes.json.gz").episodes
    by_traj: dict[str, list] = {}
    for e in g_all:
        by_traj.setdefault(str(e.trajectory_id), []).append(e)
    kept = [e for e in pool if str(e.trajectory_id) in by_traj]
    need = shares(trajectories, 2)[0]
    if len(kept) < need:
        raise ValueError(f"the pipeline kept {len(kept)} of {annotate} pool paths, {need} needed: raise --annotate")
    save_episodes(files["g"], [by_traj[str(e.trajectory_id)][j % len(by_traj[str(e.trajectory_id)])]
                               for j, e in enumerate(kept)])
    # P: hallucinating speaker on the same kept paths
    t0 = time.perf_counter()
    p_eps, halluc = reinstruct(kept, sim, make_speaker("hallucinating", seed), seed=seed, task_id=TASK["p"])
    save_episodes(files["p"], p_eps)
    (src / "p_stats.json").write_text(json.dumps({"episodes": len(p_eps), "hallucinations": halluc,
                                                  "seconds": round(time.perf_counter() - t0, 1)}, indent=1))
    rxr = load_episodes(root / "rxr" / "train" / "train_guide.json.gz").episodes
    save_episodes(files["rxr"], [rxr[i] for i in rng.permutation(len(rxr))[:trajectories]])
    val = load_episodes(root / "r2r" / "val_unseen" / "val_unseen.json.gz").episodes
    save_episodes(files["val_unseen"], [val[i] for i in np.sort(rng.permutation(len(val))[:report])])
    return files


def stage_config(run_dir: Path, sources: list[dict], args: argparse.Namespace, seed: int):
    """The composed root config of one pretraining run (``stage=pretrain``, tiny model, 1 thread)."""
    ov = ["stage=pretrain", "model=tiny", f"env.world={args.world}", "num_threads=1", f"seed={seed}",
          f"+run_dir={run_dir}", f"pretrain.num_steps={args.steps}", f"pretrain.batch_size={args.batch_size}",
          f"pretrain.val_every={args.val_every}", f"pretrain.val_samples={args.select}", "pretrain.val_split=val_seen",
          f"pretrain.optim.warmup_steps={max(1, args.steps // 20)}"]
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=ov)
    cfg.pretrain.sources = [PretrainSource(**s) for s in sources]
    if "report_split" in cfg.pretrain:  # this script scores its own fixed random val_unseen set instead
        cfg.pretrain.report_split = None
    return cfg


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="house_default")
    ap.add_argument("--out", default="runs/data_ablation")
    ap.add_argument("--trajectories", type=int, default=300, help="trajectories per mixture (equal shares)")
    ap.add_argument("--annotate", type=int, default=200, help="pool-B paths given to the annotation pipeline")
    ap.add_argument("--steps", type=int, default=500, help="pretraining steps per mixture (same for all)")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--val-every", type=int, default=50)
    ap.add_argument("--select", type=int, default=40, help="val_seen episodes for checkpoint selection")
    ap.add_argument("--report", type=int, default=200, help="val_unseen episodes scored (random, fixed)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--mixtures", nargs="+", default=list(MIXTURES), choices=list(MIXTURES))
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(1)
    from etp_rl.runtime import load_checkpoint  # noqa: PLC0415
    from etp_rl.stages import pretrain as stage  # noqa: PLC0415
    from etp_rl.stages.common import build_planner  # noqa: PLC0415
    from etp_rl.stages.pretrain_data import shuffle_instructions  # noqa: PLC0415

    out = Path(args.out)
    t_all = time.perf_counter()
    files = prepare_sources(args.world, out, trajectories=args.trajectories, annotate=args.annotate,
                            report=args.report, seed=args.data_seed)
    log.info("sources ready (%.0f s)", time.perf_counter() - t_all)
    # val_unseen report steps: rendered once, scored for every selected checkpoint
    rep_cfg = stage_config(out / "runs" / "_report", [], args, 0)
    rep_src = PretrainSource(name="r2r", task_id=1, path=str(files["val_unseen"]))
    rep_steps, rep_env = stage.source_steps(rep_cfg, rep_src, "val_unseen", -1)
    rep_shuffled = shuffle_instructions(rep_steps, seed=0)  # SAP with another episode's text: is the text read?
    log.info("val_unseen report set: %d steps / %d trajectories", len(rep_steps), rep_steps.num_traj)
    rows = []
    for name in args.mixtures:
        srcs = MIXTURES[name]
        n = shares(args.trajectories, len(srcs))
        sources = [{"name": s, "task_id": TASK[s], "weight": 1.0, "path": str(files[s]), "max_episodes": k}
                   for s, k in zip(srcs, n)]
        per_seed = []
        for seed in args.seeds:
            run_dir = out / "runs" / f"{name.replace('+', '_')}_seed{seed}"
            t0 = time.perf_counter()
            if not (run_dir / "pretrain_summary.json").is_file():
                cfg = stage_config(run_dir, sources, args, seed)
                stage.run(cfg)
            secs = time.perf_counter() - t0
            cfg = stage_config(run_dir, sources, args, seed)
            planner = build_planner(cfg, rep_env)
            ck = load_checkpoint(run_dir / "checkpoints" / "best.pt")
            planner.load_state_dict(ck["model"])
            v = stage.validate(planner, rep_steps, mask_prob=cfg.pretrain.mask_prob)
            v_shuf = stage.validate(planner, rep_shuffled, mask_prob=cfg.pretrain.mask_prob)
            sel = json.loads((run_dir / "pretrain_summary.json").read_text())["best_val_score"]
            per_seed.append({"seed": seed, "sap_acc": v["sap_acc"], "mlm_acc": v["mlm_acc"],
                             "sap_acc_shuffled_text": v_shuf["sap_acc"],
                             "best_step": int(ck["iteration"]), "val_seen_score": sel, "seconds": round(secs, 1)})
            log.info("%s seed %d: val_unseen SAP %.3f MLM %.3f (best step %d, %.0f s)", name, seed, v["sap_acc"],
                     v["mlm_acc"], ck["iteration"], secs)
        sap = [r["sap_acc"] for r in per_seed]
        mlm = [r["mlm_acc"] for r in per_seed]
        rows.append({"sources": name, "trajectories": dict(zip(srcs, n)), "sap_acc": float(np.mean(sap)),
                     "mlm_acc": float(np.mean(mlm)), "sum": float(np.mean(sap) + np.mean(mlm)),
                     "sap_acc_shuffled_text": float(np.mean([r["sap_acc_shuffled_text"] for r in per_seed])),
                     "sap_sd": float(np.std(sap)), "mlm_sd": float(np.std(mlm)), "seeds": per_seed})
    meta = {"world": args.world, "steps": args.steps, "batch_size": args.batch_size, "trajectories": args.trajectories,
            "select": f"{args.select} val_seen episodes", "report": f"{rep_steps.num_traj} val_unseen episodes, "
            f"{len(rep_steps)} expert steps", "seeds": args.seeds, "model": "tiny", "threads": 1,
            "seconds_total": round(time.perf_counter() - t_all, 1), "load_avg": os.getloadavg()}
    (out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    lines = ["| sources | trajectories | SAP acc | MLM acc | SAP + MLM | SAP acc, shuffled text |",
             "|---|---|---|---|---|---|"]
    sd = len(args.seeds) > 1
    for r in rows:
        traj = " + ".join(f"{k}" for k in r["trajectories"].values())
        sap = f"{r['sap_acc']:.3f}" + (f" ± {r['sap_sd']:.3f}" if sd else "")
        mlm = f"{r['mlm_acc']:.3f}" + (f" ± {r['mlm_sd']:.3f}" if sd else "")
        lines.append(f"| {r['sources']} | {traj} | {sap} | {mlm} | {r['sum']:.3f} | {r['sap_acc_shuffled_text']:.3f} |")
    table = "\n".join(lines)
    (out / "results.md").write_text(table + "\n")
    print(table)
    print(json.dumps(meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
