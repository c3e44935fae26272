"""Re-instruct house-world episodes with a speaker: the Prevalent-like ``P`` source of the data ablation.

    python -m etp_rl.stages.reinstruct --world house_default --episodes envs/house_default/r2r/train/train.json.gz \
        --out runs/p_train.json.gz --speaker hallucinating --limit 1000 --skip 1000
    # the same val_unseen paths in R2R-mined clauses, playable with env.dataset=$PWD/runs/clauses
    python -m etp_rl.stages.reinstruct --episodes envs/house_default/r2r/val_unseen/val_unseen.json.gz \
        --out runs/clauses/val_unseen/val_unseen.json.gz --speaker r2r_clauses --walk gt --with-gt

Each episode keeps its start, goal, reference path and trajectory id; only the instruction is replaced by the
speaker's, spoken from the path's per-viewpoint description (``describe_path`` over the reference viewpoints)
and the task id becomes the speaker's (3 = augmented for the hallucinating speaker, paper §III-A; 1 / 2 for the
concise or clause / RxR-like ones). The hallucination counts, and for the clause speaker the faithfulness
checker's violations, are summed into ``<out>.stats.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from etp_rl.data.episode import GTTrajectory, Instruction, VLNEpisode
from etp_rl.data.speakers import (
    ClauseSpeaker,
    ConciseSpeaker,
    HallucinatingSpeaker,
    HallucinationConfig,
    RxRLikeSpeaker,
)
from etp_rl.data.speakers.faithfulness import count_violations

__all__ = ["SPEAKERS", "make_speaker", "reinstruct", "main"]

log = logging.getLogger(__name__)
SPEAKERS = ("hallucinating", "concise", "rxr_like", "r2r_clauses")
_TASK = {"hallucinating": 3, "concise": 1, "rxr_like": 2, "r2r_clauses": 1}


def make_speaker(kind: str, seed: int = 0, cfg: HallucinationConfig | None = None, slot_weight: float = 1.0):
    """A speaker by name: ``hallucinating`` (Prevalent-like), ``concise`` (R2R-like), ``rxr_like`` or
    ``r2r_clauses`` (clauses mined from R2R train, as in ``house_r2rlang``; ``slot_weight``: see
    ``ClauseSpeaker``)."""
    if slot_weight != 1.0 and kind != "r2r_clauses":
        raise ValueError(f"slot_weight={slot_weight} applies to the r2r_clauses speaker only, not {kind!r}")
    if kind == "hallucinating":
        return HallucinatingSpeaker(cfg, seed=seed)
    if kind == "concise":
        return ConciseSpeaker(seed)
    if kind == "rxr_like":
        return RxRLikeSpeaker(seed)
    if kind == "r2r_clauses":
        return ClauseSpeaker(seed, slot_weight=slot_weight)
    raise ValueError(f"speaker must be one of {SPEAKERS}, got {kind!r}")


def reinstruct(episodes: Sequence[VLNEpisode], sim, speaker, *, seed: int = 0, task_id: int | None = None,
               gt: dict[str, GTTrajectory] | None = None) -> tuple[list[VLNEpisode], dict]:
    """New instructions for ``episodes`` (same paths) and the summed counts: hallucinations (hallucinating
    speaker) or ``faithfulness_violations`` (clause speaker, ``count_violations`` against the description).

    The rng of each episode is seeded by ``(seed, episode index)``, so a subset re-run gives the same texts.
    With ``gt`` (``str(episode_id)`` -> GT), the walk described is the episode's GT locations (the followed
    geodesic path, as the world generator describes it) instead of the polyline through the reference viewpoints,
    which cuts corners.
    """
    from etp_rl.sim.house.describe import describe_path  # noqa: PLC0415 (stages may import the sim)

    task = int(task_id if task_id is not None else getattr(speaker, "task_id", 3))
    totals: dict[str, int] = {}
    out = []
    for i, e in enumerate(episodes):
        if not e.reference_path or len(e.reference_path) < 2:
            raise ValueError(f"episode {e.episode_id}: re-instructing needs a reference_path of >= 2 viewpoints")
        a = sim.assets(e.scene_id)
        ref = np.asarray(e.reference_path, dtype=np.float64)[:, [0, 2]]
        g = gt.get(str(e.episode_id)) if gt is not None else None
        walk = np.asarray(g.locations, dtype=np.float64)[:, [0, 2]] if g is not None and len(g.locations) > 1 else ref
        q = e.start_rotation
        desc = describe_path(a.house, a.tensors, walk, float(2.0 * math.atan2(q[1], q[3])), ref)
        rng = np.random.default_rng([seed, i])
        if hasattr(speaker, "speak_with_errors"):
            text, h = speaker.speak_with_errors(desc, rng)
            for k, v in dataclasses.asdict(h).items():
                totals[k] = totals.get(k, 0) + int(v)
        else:
            text = speaker.speak(desc, rng)
        if isinstance(speaker, ClauseSpeaker):
            totals["faithfulness_violations"] = totals.get("faithfulness_violations", 0) + count_violations(
                [text], [desc])
        out.append(dataclasses.replace(e, instruction=Instruction(text), task_id=task))
    return out, totals


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description="Re-instruct house-world episodes with a speaker (same paths).")
    ap.add_argument("--world", default="house_default")
    ap.add_argument("--episodes", required=True, help="episode file (.json.gz) whose paths to re-instruct")
    ap.add_argument("--out", required=True, help="output episode file (.json.gz)")
    ap.add_argument("--speaker", choices=SPEAKERS, default="hallucinating")
    ap.add_argument("--skip", type=int, default=0, help="skip this many episodes first")
    ap.add_argument("--limit", type=int, default=None, help="re-instruct at most this many episodes")
    ap.add_argument("--landmark-rate", type=float, default=HallucinationConfig.landmark_rate)
    ap.add_argument("--turn-rate", type=float, default=HallucinationConfig.turn_rate)
    ap.add_argument("--room-rate", type=float, default=HallucinationConfig.room_rate)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--slot-weight", type=float, default=1.0,
                    help="r2r_clauses: weigh a template by this per room/door/object/colour slot it fills "
                         "(1: as mined; e.g. 8 prefers the clauses that name the path's rooms and things)")
    ap.add_argument("--with-gt", action="store_true",
                    help="write the written episodes' GT (from <stem>_gt.json.gz beside the episodes) beside the "
                         "output, so that the output's folder is a dataset env.dataset=<folder above it> can play")
    ap.add_argument("--walk", choices=("reference", "gt"), default="reference",
                    help="the walk the speaker describes: the polyline through the reference viewpoints, or the "
                         "GT locations beside the episodes (the followed path, as the world generator describes it)")
    args = ap.parse_args(argv)
    gt_src = Path(str(args.episodes).removesuffix(".json.gz") + "_gt.json.gz")
    for flag, wanted in (("--with-gt", args.with_gt), ("--walk gt", args.walk == "gt")):
        if wanted and not gt_src.is_file():
            ap.error(f"{flag}: no GT file {gt_src} beside the episodes")
    if args.with_gt and not str(args.out).endswith(".json.gz"):
        ap.error(f"--with-gt needs an --out ending in .json.gz, got {args.out}")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from etp_rl.data.vlnce_files import load_episodes, load_gt, save_episodes, save_gt  # noqa: PLC0415
    from etp_rl.sim.house import HouseSim  # noqa: PLC0415

    eps = load_episodes(args.episodes).episodes[args.skip:]
    eps = eps[: args.limit] if args.limit is not None else eps
    speaker = make_speaker(args.speaker, args.seed,
                           HallucinationConfig(args.landmark_rate, args.turn_rate, args.room_rate),
                           slot_weight=args.slot_weight)
    gt = load_gt(gt_src) if args.walk == "gt" else None
    new, totals = reinstruct(eps, HouseSim(args.world), speaker, seed=args.seed, task_id=_TASK[args.speaker], gt=gt)
    save_episodes(args.out, new)
    if args.with_gt:  # the GT of the episodes written (ETP builds its eval set from the GT keys)
        gt_all = gt if gt is not None else load_gt(gt_src)
        save_gt(str(args.out).removesuffix(".json.gz") + "_gt.json.gz", {str(e.episode_id): gt_all[str(e.episode_id)]
                                                                         for e in new})
    stats = {"episodes": len(new), "speaker": args.speaker, "source": str(args.episodes), "skip": args.skip,
             "slot_weight": args.slot_weight}
    if "faithfulness_violations" in totals:
        stats["faithfulness_violations"] = totals.pop("faithfulness_violations")
    stats["hallucinations"] = totals
    Path(str(args.out) + ".stats.json").write_text(json.dumps(stats, indent=1))
    log.info("wrote %d episodes to %s: %s", len(new), args.out, totals)
    return stats


if __name__ == "__main__":
    main()
