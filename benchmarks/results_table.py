"""The paper's Table I on the embedded house world: pretrain-only, DAgger SFT, GRPO RFT on val_unseen, over seeds,
plus the GRPO ablations and the shuffled-instruction control.

For each seed: ``stage=pipeline`` (pretrain -> sft -> rft, each best checkpoint evaluated on val_unseen), then the
ablations as RFT runs from the same SFT checkpoint (no sample dropout, no frozen dropout, temperature 0.5... see
``ABLATIONS``), each evaluated on val_unseen, and the final GRPO agent evaluated with shuffled instructions
(each episode gets another episode's instruction). Seeds run in parallel subprocesses (``--workers``).

    python benchmarks/results_table.py --seeds 0 1 2 --workers 2 --out runs/results_table -- <common overrides>

Writes ``<out>/table.md`` (mean ± std over seeds) and ``<out>/results.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ABLATIONS = {
    "GRPO, no sample dropout": ["rft.dropout_in_sampling=false"],
    "GRPO, no frozen dropout": ["rft.dropout_in_frozen=false"],
    "GRPO, temperature 1.5": ["rft.temperature=1.5"],
    "GRPO, mu = 2": ["rft.update_epochs=2"],
    "GRPO, rft=improved": ["rft=improved"],  # ours: no dropout in sampling or frozen parts, exact KL, ...
    "GRPO, rft=improved 2x budget": ["rft=improved", "rft.num_iters=60", "rft.eval_every=15", "rft.eval_episodes=150"],
}
SHUFFLED = ("GRPO, rft=improved",)  # variants also evaluated with shuffled instructions
KEYS = (("NE", "distance_to_goal"), ("OSR", "oracle_success"), ("SR", "success"), ("SPL", "spl"),
        ("nDTW", "ndtw"), ("SDTW", "sdtw"))


def _train(args: list[str], log: Path) -> None:
    cmd = [sys.executable, "-m", "etp_rl.train", *args]
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as f:
        f.write(" ".join(cmd) + "\n")
        f.flush()
        r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if r.returncode:
        raise RuntimeError(f"failed ({r.returncode}): {' '.join(cmd)}; see {log}")


def _eval(d: Path, ckpt: Path, common: list[str], seed: int, *extra: str) -> dict:
    if not (d / "metrics.json").exists():
        _train(["stage=eval", f"init_from={ckpt}", f"seed={seed}", f"hydra.run.dir={d}", *common, *extra],
               d / "log.txt")
    return json.loads((d / "metrics.json").read_text())


def _abl_dir(d: Path, name: str) -> Path:
    return d / ("abl_" + name.split(", ")[1].replace(" ", "_").replace("=", ""))


def _ablation(d: Path, name: str, overrides: list[str], common: list[str], seed: int, eval_extra: list[str]
              ) -> dict[str, dict]:
    a = _abl_dir(d, name)
    if not (a / "checkpoints" / "best.pt").exists():
        _train(["stage=rft", f"init_from={d / 'sft'}", f"seed={seed}", f"hydra.run.dir={a}", *common, *overrides],
               a / "log.txt")
    rows = {name: _eval(a / "eval", a, common, seed, *eval_extra)}
    if name in SHUFFLED:
        rows[f"{name}, shuffled instructions"] = _eval(a / "eval_shuffled", a, common, seed,
                                                       "eval.shuffle_instructions=true", *eval_extra)
    return rows


def run_seed(seed: int, out: Path, common: list[str], ablations: bool, eval_extra: list[str]) -> dict[str, dict]:
    """The pipeline of one seed; its ablations start (in parallel) as soon as its SFT checkpoint is final."""
    t0 = time.time()
    d = out / f"seed{seed}"
    abl_futs = {}
    with ThreadPoolExecutor(len(ABLATIONS)) as pool:
        if not (d / "results.json").exists():
            cmd = [sys.executable, "-m", "etp_rl.train", "stage=pipeline", f"seed={seed}", f"hydra.run.dir={d}",
                   *common]
            d.mkdir(parents=True, exist_ok=True)
            with open(d / "log.txt", "w") as f:
                proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
                while proc.poll() is None:
                    if ablations and not abl_futs and (d / "rft").exists():  # SFT finished: its best.pt is final
                        abl_futs = {n: pool.submit(_ablation, d, n, ov, common, seed, eval_extra)
                                    for n, ov in ABLATIONS.items()}
                    time.sleep(5)
            if proc.returncode:
                raise RuntimeError(f"pipeline of seed {seed} failed ({proc.returncode}); see {d / 'log.txt'}")
        if ablations and not abl_futs:
            abl_futs = {n: pool.submit(_ablation, d, n, ov, common, seed, eval_extra) for n, ov in ABLATIONS.items()}
        res = json.loads((d / "results.json").read_text())
        rows = {"pretrain-only": res["pretrain"], "DAgger SFT": res["sft"], "GRPO RFT": res["rft"]}
        rows["DAgger SFT, shuffled instructions"] = _eval(d / "eval_sft_shuffled", d / "sft", common, seed,
                                                          "eval.shuffle_instructions=true", *eval_extra)
        rows["GRPO RFT, shuffled instructions"] = _eval(d / "eval_rft_shuffled", d / "rft", common, seed,
                                                        "eval.shuffle_instructions=true", *eval_extra)
        for fut in abl_futs.values():
            rows |= fut.result()
    print(f"seed {seed} done in {time.time() - t0:.0f} s", flush=True)
    return rows


def collect(out: Path, seeds: list[int]) -> dict[int, dict[str, dict]]:
    """Read the finished runs under ``out`` (rows whose files are missing are left out)."""
    per_seed: dict[int, dict[str, dict]] = {}
    for seed in seeds:
        d = out / f"seed{seed}"
        rows: dict[str, dict] = {}
        for name, sub in (("pretrain-only", "eval_pretrain"), ("DAgger SFT", "eval_sft"),
                          ("DAgger SFT, shuffled instructions", "eval_sft_shuffled"), ("GRPO RFT", "eval_rft"),
                          ("GRPO RFT, shuffled instructions", "eval_rft_shuffled")):
            f = d / sub / "metrics.json"
            if f.exists():
                rows[name] = json.loads(f.read_text())
        for name in ABLATIONS:
            for row, sub in ((name, "eval"), (f"{name}, shuffled instructions", "eval_shuffled")):
                f = _abl_dir(d, name) / sub / "metrics.json"
                if f.exists():
                    rows[row] = json.loads(f.read_text())
        if rows:
            per_seed[seed] = rows
    return per_seed


def table(per_seed: dict[int, dict[str, dict]]) -> str:
    names = list(dict.fromkeys(n for rows in per_seed.values() for n in rows))
    head = "| val_unseen | " + " | ".join(k for k, _ in KEYS) + " | seeds |\n" + "|---" * (len(KEYS) + 2) + "|\n"
    lines = []
    for n in names:
        cells = []
        seeds = [s for s in per_seed if n in per_seed[s]]
        for _, m in KEYS:
            vals = [per_seed[s][n][m] for s in seeds]
            sd = statistics.pstdev(vals) if len(vals) > 1 else 0.0
            cells.append(f"{statistics.fmean(vals):.3f} ± {sd:.3f}")
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {len(seeds)} |")
    return head + "\n".join(lines) + "\n"


def pretrain_table(out: Path, seeds: list[int]) -> str:
    """SAP / MLM accuracy of each seed's best pretraining checkpoint on the reported split, with the SAP accuracy
    under shuffled instructions (equal to SAP: the planner does not read its instruction)."""
    rows = []
    for seed in seeds:
        f = out / f"seed{seed}" / "pretrain" / "pretrain_summary.json"
        if f.exists():
            rows.append(json.loads(f.read_text()))
    split = next((k.split("/")[0] for r in rows for k in r if k.endswith("/sap_acc")), None)
    if split is None:
        return ""
    keys = [("SAP acc", "sap_acc"), ("MLM acc", "mlm_acc"), ("SAP acc, shuffled instructions", "sap_acc_shuffled_text")]
    cells = []
    for _, k in keys:
        vals = [r[f"{split}/{k}"] for r in rows if f"{split}/{k}" in r]
        sd = statistics.pstdev(vals) if len(vals) > 1 else 0.0
        cells.append(f"{statistics.fmean(vals):.3f} ± {sd:.3f}")
    head = f"| pretraining, {split} expert steps | " + " | ".join(n for n, _ in keys) + " | seeds |\n"
    return head + "|---" * (len(keys) + 2) + "|\n| best checkpoint | " + " | ".join(cells) + f" | {len(rows)} |\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/results_table")
    ap.add_argument("--ablation-seeds", type=int, nargs="*", default=None,
                    help="seeds that also run the GRPO ablations (default: all seeds)")
    ap.add_argument("--ablations", nargs="*", default=None, choices=list(ABLATIONS),
                    help="which GRPO variants the ablation seeds run (default: all)")
    ap.add_argument("--collect", action="store_true", help="only tabulate the finished runs under --out")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every run (after --)")
    a = ap.parse_args()
    out = Path(a.out)
    if a.collect:
        md = table(collect(out, a.seeds)) + "\n" + pretrain_table(out, a.seeds)
        (out / "table.md").write_text(md)
        print(md)
        return 0
    if a.ablations is not None:
        for name in set(ABLATIONS) - set(a.ablations):
            del ABLATIONS[name]
    common = ["num_threads=1", *a.overrides]
    with ThreadPoolExecutor(a.workers) as pool:
        abl = set(a.seeds if a.ablation_seeds is None else a.ablation_seeds)
        eval_extra = [o for o in a.overrides if o.startswith("pipeline.eval_episodes=")]
        eval_extra = [f"eval.num_episodes={eval_extra[-1].split('=', 1)[1]}"] if eval_extra else []
        futs = {s: pool.submit(run_seed, s, out, common, s in abl, eval_extra) for s in a.seeds}
        per_seed = {s: f.result() for s, f in futs.items()}
    md = table(per_seed) + "\n" + pretrain_table(out, a.seeds)
    (out / "table.md").write_text(md)
    (out / "results.json").write_text(json.dumps(per_seed, indent=2))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
