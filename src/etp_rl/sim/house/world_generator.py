"""Generate a house world's episode files, deterministically, in one command.

    python -m etp_rl.sim.house.world_generator --world house_default

Writes, under ``envs/<world>/``: ``r2r/{split}/{split}.json.gz`` + ``{split}_gt.json.gz`` (R2R-CE format,
concise speaker or the one ``episodes.r2r.speaker`` names, R2R-CE agent: radius 0.10 m, 15 deg turns), ``rxr/{split}/{split}_guide.json.gz`` +
``{split}_guide_gt.json.gz`` (RxR-CE format, RxR-like speaker, RxR-CE agent: radius 0.18 m, 30 deg turns),
``stats.json`` (the statistics of docs/worlds.md §1) and ``preview/*.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch

from etp_rl.data.episode import Instruction, VLNEpisode
from etp_rl.data.speakers import ClauseSpeaker, ConciseSpeaker, RxRLikeSpeaker
from etp_rl.data.speakers.faithfulness import count_violations
from etp_rl.data.vlnce_files import save_episodes, save_gt
from etp_rl.sim.base import SimSettings
from etp_rl.sim.house.episode_sampler import draw_r2r, draw_rxr, follow_paths, make_episodes
from etp_rl.sim.house.house_sim import HouseSim
from etp_rl.sim.house.topdown import save_panorama_strip, save_topdown
from etp_rl.sim.house.world import SPLITS, load_world

__all__ = ["build_vocab", "episode_stats", "generate_world", "main", "tokenize"]

log = logging.getLogger(__name__)
STYLES = {"r2r": (SimSettings(), 0), "rxr": (SimSettings(turn_angle_deg=30.0, agent_radius_m=0.18,
                                                          allow_sliding=False), 1)}


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens (punctuation dropped)."""
    return re.findall(r"[a-z]+", text.lower())


def build_vocab(texts: list[str]) -> dict:
    """An R2R-CE ``instruction_vocab`` (``word_list`` with ``<pad>`` = 0 and ``<unk>`` = 1, plus the derived keys)."""
    words = ["<pad>", "<unk>"] + sorted({w for t in texts for w in tokenize(t)})
    stoi = {w: i for i, w in enumerate(words)}
    return {"word_list": words, "word2idx_dict": stoi, "stoi": stoi, "itos": words, "num_vocab": len(words),
            "UNK_INDEX": 1, "PAD_INDEX": 0}


def episode_stats(eps: list[VLNEpisode]) -> dict:
    """Geodesic distance (mean, 5th/95th pct), words per instruction, reference points, rooms per path."""
    if not eps:
        return {"episodes": 0}
    g = np.array([e.info["geodesic_distance"] for e in eps])
    pl = np.array([e.info["path_length"] for e in eps])
    w = np.array([len(tokenize(e.instruction.instruction_text)) for e in eps])
    rp = np.array([len(e.reference_path) for e in eps])
    rooms = np.array([len(e.info["rooms"]) for e in eps])
    return {"episodes": len(eps), "scenes": len({e.scene_id for e in eps}),
            "geodesic_mean_m": round(float(g.mean()), 2), "geodesic_p5_m": round(float(np.percentile(g, 5)), 2),
            "geodesic_p95_m": round(float(np.percentile(g, 95)), 2), "path_length_mean_m": round(float(pl.mean()), 2),
            "words_mean": round(float(w.mean()), 1), "reference_points_mean": round(float(rp.mean()), 2),
            "rooms_per_path_mean": round(float(rooms.mean()), 2)}


SPEAKERS = {"concise": ConciseSpeaker, "rxr_like": RxRLikeSpeaker, "r2r_clauses": ClauseSpeaker}


def _speaker(name: str, seed: int, options: dict | None = None):
    """The speaker a manifest names (``episodes.<style>.speaker``; default concise for r2r, rxr_like for rxr),
    with the keyword arguments of ``episodes.<style>.speaker_options``."""
    if name not in SPEAKERS:
        raise ValueError(f"unknown speaker {name!r} in the world manifest's episodes; speakers: {sorted(SPEAKERS)}")
    try:
        return SPEAKERS[name](seed, **(options or {}))
    except TypeError as e:
        raise ValueError(f"speaker_options {options} do not fit the {name!r} speaker: {e}") from e


def _quota(n: int, houses: int) -> list[int]:
    return [n // houses + (1 if i < n % houses else 0) for i in range(houses)]


def generate_world(world_name: str, out: Path | None = None, scale: float = 1.0, previews: bool = True) -> dict:
    """Generate every split and style of ``world_name``'s manifest; returns the statistics."""
    world = load_world(world_name)
    out = Path(out) if out is not None else world.root
    spec = world.manifest["episodes"]
    seed = int(spec["seed"])
    stats: dict = {}
    for style, (settings, style_idx) in STYLES.items():
        if style not in spec:
            continue
        sim = HouseSim(world_name, batch_size=1, settings=settings)
        speaker = _speaker(spec[style].get("speaker", "concise" if style == "r2r" else "rxr_like"), seed,
                           spec[style].get("speaker_options"))
        lo, hi = float(spec[style]["min_geodesic_m"]), float(spec[style]["max_geodesic_m"])
        per_split: dict[str, tuple[list, dict]] = {}
        violations: dict[str, int] = {}
        next_id = 1
        for split_idx, split in enumerate(SPLITS):
            n = max(1, int(round(int(spec[style][split]) * scale)))
            sids = world.scene_ids(split)
            eps_all, gt_all = [], {}
            t0 = time.perf_counter()
            for hi_, (sid, q) in enumerate(zip(sids, _quota(n, len(sids)))):
                if q == 0:
                    continue
                rng = np.random.default_rng([seed, style_idx, split_idx, hi_])
                kw = {k: float(spec[style][k]) for k in ("mean_m", "sd_m") if k in spec[style] and style == "r2r"}
                draw = draw_r2r if style == "r2r" else draw_rxr
                drafts = [d for d in (draw(sim, sid, rng, lo, hi, **kw) for _ in range(q)) if d is not None]
                gts = follow_paths(sim, sid, drafts)
                eps, gt, descs = make_episodes(sim, drafts, gts, speaker, rng, next_id, rxr_ids=style == "rxr")
                if isinstance(speaker, ClauseSpeaker):
                    violations[split] = violations.get(split, 0) + count_violations(
                        [e.instruction.instruction_text for e in eps], descs)
                next_id += len(eps)
                eps_all += eps
                gt_all.update(gt)
            per_split[split] = (eps_all, gt_all)
            log.info("%s/%s: %d episodes in %.1fs", style, split, len(eps_all), time.perf_counter() - t0)
        vocab = build_vocab([e.instruction.instruction_text for eps, _ in per_split.values() for e in eps]) \
            if style == "r2r" else None
        for split, (eps, gt) in per_split.items():
            if vocab is not None:
                stoi = vocab["stoi"]
                eps = [dataclasses.replace(e, instruction=Instruction(
                    e.instruction.instruction_text, tuple(stoi.get(w, 1) for w in tokenize(e.instruction.instruction_text))))
                    for e in eps]
            stem = split if style == "r2r" else f"{split}_guide"
            save_episodes(out / style / split / f"{stem}.json.gz", eps, vocab)
            save_gt(out / style / split / f"{stem}_gt.json.gz", gt)
            stats[f"{style}/{split}"] = episode_stats(eps)
            if split in violations:  # the clause speaker's instructions, checked word by word (faithfulness)
                stats[f"{style}/{split}"]["faithfulness_violations"] = violations[split]
            if previews and split == "val_unseen":
                _previews(sim, out / "preview", style, eps[:2], gt)
    (out / "stats.json").write_text(json.dumps(stats, indent=1) + "\n")
    return stats


def _previews(sim: HouseSim, folder: Path, style: str, eps: list[VLNEpisode], gt: dict) -> None:
    for k, e in enumerate(eps):
        house = sim.assets(e.scene_id).house
        traj = np.asarray(gt[str(e.episode_id)].locations)
        save_topdown(folder / f"{style}_{k}.png", house, traj, np.asarray(e.reference_path),
                     title=f"{e.scene_id}  episode {e.episode_id}", instruction=e.instruction.instruction_text)
        if style == "r2r" and k == 0:
            sim1 = HouseSim(sim.world.root, batch_size=1, settings=dataclasses.replace(sim.settings, image_size=96))
            yaw = 2 * float(np.arctan2(e.start_rotation[1], e.start_rotation[3]))
            sim1.reset([e.scene_id], torch.tensor([e.start_position]), torch.tensor([yaw]))
            rgb, depth = sim1.panorama(torch.arange(1))
            save_panorama_strip(folder / f"{style}_{k}_panorama.png", rgb[0].numpy(), depth[0].numpy())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="house_default", help="world name under envs/ (or a folder with manifest.json)")
    ap.add_argument("--out", default=None, help="output folder (default: the world's folder)")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply every split size (quick trials)")
    ap.add_argument("--no-previews", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    try:
        stats = generate_world(args.world, args.out, args.scale, not args.no_previews)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
