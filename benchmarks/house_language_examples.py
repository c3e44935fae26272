"""Side-by-side instructions of the clause speaker (R2R-worded) and the concise speaker for the same house paths.

    PYTHONPATH=src python benchmarks/house_language_examples.py --world house_r2rlang --n 20

Draws ``--n`` R2R-style paths in the world's train houses (a fixed seed), describes each, and prints a Markdown
table: the path's rooms, the clause speaker's instruction (with its faithfulness-check violations) and the
concise speaker's.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from etp_rl.data.speakers import ClauseSpeaker, ConciseSpeaker
from etp_rl.data.speakers.faithfulness import check_instruction
from etp_rl.sim.house.describe import describe_path
from etp_rl.sim.house.episode_sampler import draw_r2r
from etp_rl.sim.house.house_sim import HouseSim


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="house_r2rlang")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    sim = HouseSim(args.world, batch_size=1)
    clause, concise = ClauseSpeaker(args.seed), ConciseSpeaker(args.seed)
    sids = sim.world.scene_ids("train")
    print("| # | rooms on the path | clause speaker (R2R clauses) | concise speaker |")
    print("|---|---|---|---|")
    k = 0
    while k < args.n:
        rng = np.random.default_rng([args.seed, k])
        d = draw_r2r(sim, sids[k % len(sids)], rng, 6.5, 22.0, mean_m=11.5, sd_m=3.0)
        if d is None:
            continue
        a = sim.assets(d.scene_id)
        desc = describe_path(a.house, a.tensors, d.path, d.start_yaw, d.reference)
        text = clause.speak(desc, np.random.default_rng([args.seed, k, 1]))
        bad = check_instruction(text, desc)
        flag = f" **violations: {bad}**" if bad else ""
        print(f"| {k + 1} | {' → '.join(desc.rooms)} | {text}{flag} | "
              f"{concise.speak(desc, np.random.default_rng([args.seed, k, 2]))} |")
        k += 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
