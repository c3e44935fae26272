"""The annotation pipeline (paper §III-A): trajectories -> composites -> one request -> six instructions.

World-agnostic: views come either with the trajectory (``TrajectoryInput.views``) or from a
``render_fn(scene_id, positions [n,3], yaws [n]) -> [n, V, 3, H, W] uint8`` (V = 12 panorama or 3 = L/F/R),
so this data-layer module never imports a simulator; ``etp_rl.stages.annotate`` wires the house world in.

Per trajectory: headings (start heading at v0, arrival direction after), edge cases (backward first move ->
v0 faces v1 and "Turn around, " is prepended; arrow outside the composite later -> dropped and counted),
composites with red arrows, three split schemes, the prompt, one client call, parse (failures recorded and
optionally re-asked), six instructions. Requests go to the client in batches of ``batch_size``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from ..episode import Goal, Instruction, VLNEpisode
from .composite import make_composites, save_png
from .geometry import trajectory_headings
from .prompt import AnnotationParseError, assemble_instructions, build_prompt, parse_answer, prepend_turn_around
from .records import AnnotationRequest, AnnotatorClient, ViewpointTruth, request_key
from .segmentation import split_schemes
from .stats import AnnotationStats, text_stats

__all__ = [
    "RenderFn",
    "TrajectoryInput",
    "AnnotatedTrajectory",
    "AnnotateConfig",
    "prepare_request",
    "annotate_trajectories",
    "to_episodes",
    "AUGMENTED_TASK_ID",
]

log = logging.getLogger(__name__)
AUGMENTED_TASK_ID = 3  # docs/architecture.md §4.7: 3 = augmented / LLM-annotated
RenderFn = Callable[[str, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TrajectoryInput:
    """One trajectory to annotate.

    Attributes:
        traj_id: unique id (string form is used for caching and seeding).
        scene_id: scene the trajectory is in (passed to ``render_fn``).
        positions: ``[n, 3]`` viewpoint positions (Habitat coordinates).
        start_yaw: the episode's start heading (radians).
        truth: per-viewpoint ground truth (needed by the offline annotator).
        views: optional precomputed views ``[n, V, 3, H, W]`` rendered at :func:`trajectory_headings` yaws.
        source_instruction: an existing instruction for this path (e.g. a speaker's), for the statistics.
    """

    traj_id: str
    scene_id: str
    positions: np.ndarray
    start_yaw: float
    truth: tuple[ViewpointTruth, ...] | None = None
    views: np.ndarray | None = None
    source_instruction: str | None = None


@dataclass(frozen=True)
class AnnotatedTrajectory:
    """Six instructions (scheme-major: scheme A desc 1, A desc 2, B 1, B 2, C 1, C 2) for one trajectory."""

    traj_id: str
    scene_id: str
    positions: np.ndarray
    start_yaw: float
    instructions: tuple[str, ...]
    turn_around: bool


@dataclass
class AnnotateConfig:
    """Pipeline options."""

    seed: int = 0
    """seeds the split schemes per trajectory (with the trajectory id)."""
    hfov_deg: float = 90.0
    """HFOV of each of the three views (paper: 90°)."""
    batch_size: int = 16
    """requests handed to the client at a time (the Gemini client runs them concurrently)."""
    parse_retries: int = 1
    """re-ask this many times (new cache key) when an answer does not parse; 0 = record and move on."""
    png_dir: str | None = None
    """write the composites of the first ``png_limit`` trajectories here as PNG, for inspection."""
    png_limit: int = 8


def _seed(traj_id: str, seed: int) -> int:
    import hashlib

    return int.from_bytes(hashlib.sha256(f"{seed}:{traj_id}".encode()).digest()[:8], "little")


def prepare_request(
    traj: TrajectoryInput, render_fn: RenderFn | None, cfg: AnnotateConfig
) -> tuple[AnnotationRequest | None, bool]:
    """Build the request of one trajectory; ``(None, turn_around)`` when it must be dropped."""
    pos = np.asarray(traj.positions, dtype=np.float64)
    h = trajectory_headings(pos, traj.start_yaw, hfov_deg=cfg.hfov_deg)
    if not h.keep:
        return None, h.turn_around
    if traj.views is not None:
        views = np.asarray(traj.views)
    elif render_fn is not None:
        views = np.asarray(render_fn(traj.scene_id, pos.astype(np.float32), h.yaws.astype(np.float32)))
    else:
        raise ValueError(f"trajectory {traj.traj_id}: no views and no render_fn")
    if views.shape[0] != pos.shape[0]:
        raise ValueError(f"trajectory {traj.traj_id}: {views.shape[0]} view sets for {pos.shape[0]} viewpoints")
    rel = np.append(h.rel_next, np.nan)  # last viewpoint: no arrow
    comps = make_composites(views, rel, hfov_deg=cfg.hfov_deg)
    schemes = split_schemes(pos.shape[0], np.random.default_rng(_seed(str(traj.traj_id), cfg.seed)))
    prompt = build_prompt(pos.shape[0], schemes)
    req = AnnotationRequest(
        key=request_key(prompt, comps),
        traj_id=str(traj.traj_id),
        prompt=prompt,
        composites=comps,
        schemes=schemes,
        rel_next=tuple(float(x) for x in h.rel_next),
        truth=traj.truth,
    )
    return req, h.turn_around


def _batches(it: Iterable[TrajectoryInput], n: int) -> Iterator[list[TrajectoryInput]]:
    buf: list[TrajectoryInput] = []
    for x in it:
        buf.append(x)
        if len(buf) == n:
            yield buf
            buf = []
    if buf:
        yield buf


def annotate_trajectories(
    trajectories: Iterable[TrajectoryInput],
    client: AnnotatorClient,
    *,
    render_fn: RenderFn | None = None,
    cfg: AnnotateConfig | None = None,
) -> tuple[list[AnnotatedTrajectory], AnnotationStats]:
    """Annotate a stream of trajectories; never raises for one bad trajectory or answer.

    Returns:
        The annotated trajectories (six instructions each) and the run's :class:`AnnotationStats`.
    """
    cfg = cfg or AnnotateConfig()
    stats = AnnotationStats(model_id=client.model_id)
    results: list[AnnotatedTrajectory] = []
    src_texts: list[str] = []
    hits0 = getattr(client, "hits", 0)
    n_png = 0
    for batch in _batches(trajectories, cfg.batch_size):
        pending: list[tuple[TrajectoryInput, AnnotationRequest, bool]] = []
        for t in batch:
            stats.trajectories_in += 1
            if t.source_instruction:
                src_texts.append(t.source_instruction)
            req, turn = prepare_request(t, render_fn, cfg)
            if req is None:
                stats.dropped_arrow_out_of_view += 1
                continue
            if cfg.png_dir is not None and n_png < cfg.png_limit:
                for i, img in enumerate(req.composites):
                    save_png(Path(cfg.png_dir) / f"{req.traj_id}_v{i}.png", img)
                n_png += 1
            pending.append((t, req, turn))
        for attempt in range(cfg.parse_retries + 1):
            if not pending:
                break
            responses = client.annotate([r for _, r, _ in pending])
            retry = []
            for (t, req, turn), resp in zip(pending, responses, strict=True):
                if resp.text is None:
                    stats.client_errors += 1
                    stats.failures[req.traj_id] = resp.error or "no answer"
                    continue
                try:
                    instr = assemble_instructions(parse_answer(resp.text, req.schemes))
                except AnnotationParseError as e:
                    stats.parse_failures += 1
                    stats.failures[req.traj_id] = f"parse: {e}"
                    if attempt < cfg.parse_retries:  # same inputs, new key: a fresh sample
                        req = AnnotationRequest(**{**req.__dict__, "key": request_key(
                            req.prompt, req.composites, extra=f"retry{attempt + 1}")})
                        retry.append((t, req, turn))
                    continue
                stats.failures.pop(req.traj_id, None)
                if turn:
                    instr = [prepend_turn_around(s) for s in instr]
                    stats.turn_around += 1
                results.append(AnnotatedTrajectory(
                    traj_id=req.traj_id, scene_id=t.scene_id, positions=np.asarray(t.positions, np.float32),
                    start_yaw=float(t.start_yaw), instructions=tuple(instr), turn_around=turn))
            pending = retry
    stats.cache_hits = getattr(client, "hits", 0) - hits0
    stats.annotated = len(results)
    ts = text_stats(s for r in results for s in r.instructions)
    stats.instructions, stats.mean_words, stats.vocab_size = ts.instructions, ts.mean_words, ts.vocab_size
    stats.instructions_per_trajectory = ts.instructions / max(len(results), 1)
    if src_texts:
        ss = text_stats(src_texts)
        stats.source_mean_words, stats.source_vocab_size = ss.mean_words, ss.vocab_size
    log.info("annotated %d/%d trajectories (%d dropped, %d parse failures, %d client errors)",
             stats.annotated, stats.trajectories_in, stats.dropped_arrow_out_of_view, stats.parse_failures,
             stats.client_errors)
    return results, stats


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, math.sin(yaw / 2.0), 0.0, math.cos(yaw / 2.0))  # [x, y, z, w] about +y


def to_episodes(
    annotated: Iterable[AnnotatedTrajectory], *, first_episode_id: int = 0, goal_radius: float = 3.0,
    task_id: int = AUGMENTED_TASK_ID,
) -> list[VLNEpisode]:
    """One :class:`VLNEpisode` per instruction (task id 3), six per trajectory; start = the original heading."""
    out, eid = [], first_episode_id
    for a in annotated:
        path = tuple(tuple(float(v) for v in p) for p in np.asarray(a.positions))
        for k, text in enumerate(a.instructions):
            out.append(VLNEpisode(
                episode_id=eid, trajectory_id=a.traj_id, scene_id=a.scene_id, start_position=path[0],
                start_rotation=_yaw_quat(a.start_yaw), instruction=Instruction(instruction_text=text),
                goals=(Goal(position=path[-1], radius=goal_radius),), reference_path=path,
                info={"annotation": {"scheme": "ABC"[k // 2], "description": k % 2, "turn_around": a.turn_around}},
                task_id=task_id))
            eid += 1
    return out
