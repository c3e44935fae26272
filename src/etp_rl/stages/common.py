"""Pieces every stage uses: the run folder, env/planner construction, planner weights, evaluation.

Kept here (not in each stage) so each stage file reads top to bottom as one loop.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm.auto import tqdm

from etp_rl.envs import METRIC_KEYS, TopoNavEnv
from etp_rl.envs.factory import env_config, make_env
from etp_rl.envs.selection import subset_of
from etp_rl.models import ETPPlanner, make_planner
from etp_rl.perception import CachedFeaturizer
from etp_rl.config.validation import check_config
from etp_rl.runtime import load_checkpoint, lock_run_folder, seed_everything
from etp_rl.runtime.device import (
    cap_threads, launcher_threads, precision_for_device, resolve_device, rollout_kwargs,
)
from etp_rl.runtime.distributed import init_distributed
from etp_rl.runtime.trackers import open_trackers

__all__ = [
    "RunContext", "NullLogger", "start_run", "build_env", "build_planner", "load_planner_weights", "subset_of",
    "evaluate", "selection_score", "aggregate_rows", "derangement", "feature_cache_stats",
]

log = logging.getLogger(__name__)


@dataclass
class RunContext:
    run_dir: Path
    resume: bool
    rank: int = 0
    world_size: int = 1
    keep_checkpoints: int = 2
    device: torch.device = torch.device("cpu")  # the learner's (planner, losses, optimiser, update batches)
    trackers: Any = None  # runtime.trackers.Trackers of ``cfg.logger`` on rank 0 (None: metrics.jsonl only)

    @property
    def is_main(self) -> bool:
        return self.rank == 0


class NullLogger:
    """Stands in for ``MetricsLogger`` on ranks > 0 (only rank 0 writes)."""

    jsonl = None

    def log(self, row: dict[str, Any]) -> None:
        pass


def _hydra_output_dir() -> Path | None:
    try:
        from hydra.core.hydra_config import HydraConfig  # noqa: PLC0415

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # not running under @hydra.main (tests call stages directly)
        return None


def start_run(cfg: DictConfig) -> RunContext:
    """Check the whole config, join torchrun's group (if any), seed (seed + rank), pick the run folder (Hydra's,
    or ``cfg.run_dir``), lock it and write the resolved config before step 1 (rank 0)."""
    check_config(cfg)  # every key's type and range, before any expensive work
    device = resolve_device(cfg.get("device", "auto"))
    rank, world = init_distributed(device)
    cap_threads(cfg.get("num_threads") or launcher_threads())  # parallel sweep jobs share the cores
    run_dir = Path(cfg.get("run_dir") or _hydra_output_dir() or Path.cwd() / "runs" / cfg.stage.name)
    if rank == 0:
        lock_run_folder(run_dir)  # a second run in this folder fails here, naming the process that holds it
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        log.info("run folder: %s (device %s, %d torch threads)", run_dir, device, torch.get_num_threads())
    seed_everything(int(cfg.seed) + rank)
    trackers = open_trackers(cfg.get("logger"), run_dir, exp_name=f"{cfg.stage.name}-{run_dir.name}",
                             settings=cfg.get("trackers"),
                             config=OmegaConf.to_container(cfg, resolve=True) if cfg.get("logger") else None,
                             ) if rank == 0 else None
    return RunContext(run_dir=run_dir, resume=bool(cfg.get("resume", False)), rank=rank, world_size=world,
                      keep_checkpoints=int(cfg.get("keep_checkpoints", 2)), device=device, trackers=trackers)


def build_env(
    cfg: DictConfig, *, split: str, num_envs: int, subset: str = "all", seed: int = 0,
    episode_filter: Callable[[Any], bool] | None = None, max_episodes: int = -1, worker_id: int = 0,
    num_workers: int = 1, episodes: Sequence[Any] | None = None, **overrides: Any,
) -> TopoNavEnv:
    """``make_env(cfg.env)`` on ``split`` with ``num_envs`` slots; ``subset`` picks the 90/10 part of train.

    ``episodes`` replaces the world's episodes of ``split`` (e.g. a speaker's file over the same houses; no GT).
    """
    c = env_config(cfg.env, split=split, num_envs=num_envs, **overrides)
    return make_env(c, episodes=episodes, seed=seed, worker_id=worker_id, num_workers=num_workers, subset=subset,
                    episode_filter=episode_filter, max_episodes=max_episodes)


def feature_cache_stats(env: Any, prefix: str) -> dict[str, float]:
    """``{prefix}/feature_cache_hit_rate`` and ``_encoded`` (so far), and ``_panoramas`` (kept now) of an
    in-process env whose featuriser keeps features (``env.perception.feature_cache``); else empty."""
    f = getattr(env, "featurizer", None)
    if not isinstance(f, CachedFeaturizer):
        return {}
    return {f"{prefix}/feature_cache_hit_rate": f.hit_rate, f"{prefix}/feature_cache_encoded": f.encoded,
            f"{prefix}/feature_cache_panoramas": len(f)}


def derangement(n: int, *, seed: int = 0, shift: int = 1) -> torch.Tensor:
    """``src`` [n]: a seeded permutation with ``src[i] != i`` for all i (n >= 2), for shuffled-instruction controls.

    Items are put in a random cycle and each takes the item ``shift`` places before it (any shift not a multiple
    of n gives a derangement).
    """
    if n < 2:
        raise ValueError(f"a derangement needs at least 2 items, got {n}")
    order = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    src = torch.empty(n, dtype=torch.long)
    src[order] = order.roll(shift)
    return src


def build_planner(cfg: DictConfig, env: TopoNavEnv) -> ETPPlanner:
    """The planner of ``cfg.model`` with feature sizes taken from the env's featuriser, on ``cfg.device``."""
    device = resolve_device(cfg.get("device", "auto"))
    model_cfg = OmegaConf.to_container(cfg.model, resolve=True)
    model_cfg.update(rgb_dim=env.dims.rgb_dim, depth_dim=env.dims.depth_dim)
    model_cfg.pop("name", None)
    return make_planner(precision_for_device(model_cfg, device)).to(device)


def load_planner_weights(planner: ETPPlanner, init_from: str | Path) -> dict[str, Any]:
    """Load ``model`` weights from a checkpoint file or a run folder (its ``best.pt``, else the latest)."""
    path = Path(init_from)
    if path.is_dir() and (path / "checkpoints" / "best.pt").is_file():
        path = path / "checkpoints" / "best.pt"
    ckpt = load_checkpoint(path)
    missing, unexpected = planner.load_state_dict(ckpt["model"], strict=False)
    if unexpected or [k for k in missing if "mlm_head" not in k]:
        raise ValueError(f"checkpoint {path} does not fit cfg.model: missing {missing[:5]}, unexpected {unexpected[:5]}")
    log.info("loaded planner weights from %s (stage %s, iteration %s)", path, ckpt.get("stage"), ckpt.get("iteration"))
    return ckpt


def selection_score(summary: dict[str, float], metric: str) -> float:
    """``"sr+spl"`` -> SR + SPL, ``"ndtw+sdtw"`` -> nDTW + SDTW, or a single metric name."""
    names = {"sr": "success", "spl": "spl", "ndtw": "ndtw", "sdtw": "sdtw", "osr": "oracle_success"}
    return float(sum(summary[names.get(m, m)] for m in metric.split("+")))


@torch.no_grad()
def evaluate(
    env: TopoNavEnv,
    policy: TensorDictModuleBase,
    *,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    on_episode: Callable[[dict[str, Any], TensorDictBase], None] | None = None,
    trace: Callable[[dict[str, Any], TensorDictBase, TopoNavEnv], None] | None = None,
    progress: bool = True,
    desc: str = "eval",
) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Play every episode of a sequential-schedule env once; returns (mean metrics, per-episode rows).

    ``on_episode(row, env)`` runs right after each batch of episodes ends, while the env still holds their paths
    (``env.recorder``, row ``"_slot"``), e.g. to append a JSONL row or draw a picture. ``trace(row, traj, env)``
    runs just before it with the batch's rollout ``traj`` [B,T] (``etp_rl.report.TraceWriter``).
    """
    if env.scheduler.mode != "sequential":
        raise ValueError("evaluate() needs an env with schedule='sequential' (every episode exactly once)")
    env.scheduler.seed_stream(env.scheduler.seed)  # restart the split: repeated evaluations see the same episodes
    total = len(env.scheduler.share)
    rows: list[dict[str, Any]] = []
    bar = tqdm(total=total, desc=desc, disable=not progress, dynamic_ncols=True)
    was_training = policy.training
    policy.eval()
    B = env.batch_size[0]
    while True:
        td = env.reset()
        live = td["dataset_index"] >= 0
        if not bool(live.any()):
            break
        with set_exploration_type(exploration):
            traj = env.rollout(env.max_steps + 1, policy, auto_reset=False, tensordict=td, break_when_all_done=True,
                               **rollout_kwargs())  # observations to the policy's device, actions back
        done = traj["next", "done"].squeeze(-1)  # [B,T]
        last = done.float().argmax(1)  # first done step of each row
        final = traj["next"][torch.arange(B), last]
        for i in live.nonzero().flatten().tolist():
            ds = int(td["dataset_index"][i])
            bar.update(1)
            ep = env.episodes.episodes[ds]
            row = {"dataset_index": ds, "episode_id": ep.episode_id, "scene_id": ep.scene_id,
                   **{k: float(final["metrics", k][i]) for k in METRIC_KEYS},
                   "geodesic_distance": float(env.episodes.shortest[ds])}  # start -> goal (NaN if unknown)
            rows.append(row)
            if trace is not None:
                trace({**row, "_slot": i}, traj, env)
            if on_episode is not None:
                on_episode({**row, "_slot": i}, env)
    bar.close()
    if was_training:
        policy.train()
    summary = aggregate_rows(rows)
    return summary, rows


def aggregate_rows(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Unweighted mean over episodes of every metric (docs/conventions.md §4.4)."""
    if not rows:
        return {k: float("nan") for k in METRIC_KEYS} | {"num_episodes": 0}
    out = {k: sum(r[k] for r in rows) / len(rows) for k in METRIC_KEYS}
    out["num_episodes"] = len(rows)
    return out
