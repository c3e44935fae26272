"""The paper's data-composition ablation on the house world: R2R, R2R+P, R2R+G, R2R+P+G, R2R+P+G+RxR.

Each mixture is a pretraining set of the SAME size (``--budget`` records; equal shares per source) built with
``etp_rl.data.pretrain.build_pretrain_set`` from episode files:

* ``r2r``  concise speaker episodes (task 1), ``p`` Prevalent-like hallucinating-speaker episodes (task 3),
* ``g``    annotation-pipeline episodes (``python -m etp_rl.stages.annotate``, task 3), ``rxr`` RxR-like (task 2).

Then each set is pretrained with the same step budget and scored by SAP + MLM accuracy on val_unseen, through
``etp_rl.stages.pretrain.pretrain_on_set(set_dir, val_episodes, steps=..., seed=...) -> {"sap_acc", "mlm_acc"}``.
That function belongs to the pretraining stage (another issue); until it exists this script builds and
describes the five sets and exits with status 2 saying so (it never invents scores).

    python benchmarks/data_ablation.py --r2r r2r.json.gz --p p.json.gz --g g.json.gz --rxr rxr.json.gz \
        --val val_unseen.json.gz --budget 20000 --steps 2000 --out runs/data_ablation
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import numpy as np

from etp_rl.data.pretrain import PretrainSet, build_pretrain_set, episodes_source

MIXTURES = {
    "R2R": ("r2r",),
    "R2R+P": ("r2r", "p"),
    "R2R+G": ("r2r", "g"),
    "R2R+P+G": ("r2r", "p", "g"),
    "R2R+P+G+RxR": ("r2r", "p", "g", "rxr"),
}
TASK = {"r2r": 1, "p": 3, "g": 3, "rxr": 2}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for s in TASK:
        ap.add_argument(f"--{s}", required=True, help=f"episode file of source {s}")
    ap.add_argument("--val", required=True, help="val_unseen episode file (R2R-style) for SAP/MLM accuracy")
    ap.add_argument("--budget", type=int, default=20000, help="records per mixture (same for all)")
    ap.add_argument("--steps", type=int, default=2000, help="pretraining steps per mixture (same for all)")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--out", default="runs/data_ablation")
    args = ap.parse_args()
    out = Path(args.out)
    sets = {}
    for name, srcs in MIXTURES.items():
        d = out / name.replace("+", "_")
        if not (d / "manifest.json").exists():
            build_pretrain_set([episodes_source(s, getattr(args, s), TASK[s], 1.0) for s in srcs], d,
                               total=args.budget)
        ds = PretrainSet(d)
        sets[name] = d
        print(f"{name:14s} {len(ds)} records, task ids {np.bincount(ds.task_ids(), minlength=4)[1:].tolist()}")
    try:
        stage = importlib.import_module("etp_rl.stages.pretrain")
        run = stage.pretrain_on_set
    except (ImportError, AttributeError):
        print("etp_rl.stages.pretrain.pretrain_on_set is not available yet: sets built, no scores", file=sys.stderr)
        return 2
    rows = []
    for name, d in sets.items():
        scores = [run(d, args.val, steps=args.steps, seed=s) for s in range(args.seeds)]
        sap = float(np.mean([r["sap_acc"] for r in scores]))
        mlm = float(np.mean([r["mlm_acc"] for r in scores]))
        rows.append({"sources": name, "sap_acc": sap, "mlm_acc": mlm, "sum": sap + mlm})
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("| sources | SAP acc | MLM acc | SAP + MLM |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['sources']} | {r['sap_acc']:.3f} | {r['mlm_acc']:.3f} | {r['sum']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
