"""Pieces every stage uses: the run folder, env/planner construction, checkpoint loading, evaluation.

Kept here (not in each stage) so each stage file reads top to bottom as one loop (STYLE §7).
"""

from __future__ import annotations

import hashlib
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
from etp_rl.envs.factory import WORLDS, env_config, make_env
from etp_rl.models import ETPPlanner, make_planner
from etp_rl.runtime import load_checkpoint, seed_everything
from etp_rl.runtime.device import (
    cap_threads, launcher_threads, precision_for_device, resolve_device, rollout_kwargs,
)
from etp_rl.runtime.distributed import init_distributed
from etp_rl.runtime.trackers import open_trackers

__all__ = [
    "RunContext", "NullLogger", "start_run", "build_env", "build_planner", "load_planner_weights", "subset_of",
    "evaluate", "selection_score", "aggregate_rows", "env_state", "load_env_state", "restore_training_state", "resume_or_init",
    "derangement",
]

log = logging.getLogger(__name__)


@dataclass
class RunContext:
    run_dir: Path
    resume: bool
    rank: int = 0
    world_size: int = 1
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
    """Join torchrun's group (if any), seed (seed + rank), pick the run folder (Hydra's, or ``cfg.run_dir``) and
    write the resolved config before step 1 (rank 0)."""
    device = resolve_device(cfg.get("device", "auto"))
    rank, world = init_distributed(device)
    cap_threads(cfg.get("num_threads") or launcher_threads())  # parallel sweep jobs share the cores
    run_dir = Path(cfg.get("run_dir") or _hydra_output_dir() or Path.cwd() / "runs" / cfg.stage.name)
    if rank == 0:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        log.info("run folder: %s (device %s, %d torch threads)", run_dir, device, torch.get_num_threads())
    seed_everything(int(cfg.seed) + rank)
    trackers = open_trackers(cfg.get("logger"), run_dir, exp_name=f"{cfg.stage.name}-{run_dir.name}",
                             settings=cfg.get("trackers"),
                             config=OmegaConf.to_container(cfg, resolve=True) if cfg.get("logger") else None,
                             ) if rank == 0 else None
    return RunContext(run_dir=run_dir, resume=bool(cfg.get("resume", False)), rank=rank, world_size=world,
                      device=device, trackers=trackers)


def subset_of(trajectory_id: Any, subset: str, *, num_buckets: int = 10, rft_buckets: int = 1) -> bool:
    """The paper's 90/10 split of the training episodes, by trajectory (all instructions of a path together).

    ``subset``: ``"all"``, ``"sft"`` (buckets ``rft_buckets..9``: 90 %) or ``"rft"`` (the other 10 %).
    """
    if subset == "all":
        return True
    if subset not in ("sft", "rft"):
        raise ValueError(f"train_subset must be 'all', 'sft' or 'rft', got {subset!r}")
    bucket = int(hashlib.sha1(str(trajectory_id).encode()).hexdigest(), 16) % num_buckets
    return (bucket < rft_buckets) == (subset == "rft")


def build_env(
    cfg: DictConfig, *, split: str, num_envs: int, subset: str = "all", seed: int = 0,
    episode_filter: Callable[[Any], bool] | None = None, max_episodes: int = -1, worker_id: int = 0,
    num_workers: int = 1, episodes: Sequence[Any] | None = None, **overrides: Any,
) -> TopoNavEnv:
    """``make_env(cfg.env)`` on ``split`` with ``num_envs`` slots; ``subset`` picks the 90/10 part of train.

    ``episodes`` replaces the world's episodes of ``split`` (e.g. a speaker's file over the same houses).
    """
    c = env_config(cfg.env, split=split, num_envs=num_envs, **overrides)
    if c.name == "r2r_graph":  # real R2R on the MP3D graphs: episodes come tensorised from the graph loader
        return _build_graph_env(c, subset=subset, seed=seed, episode_filter=episode_filter,
                                max_episodes=max_episodes, worker_id=worker_id, num_workers=num_workers)
    if c.name not in WORLDS:
        raise ValueError(f"env.name={c.name!r} is not a known world; known: {sorted(WORLDS)}")
    sim, world_episodes, gt = WORLDS[c.name](c, num_envs, split)
    if episodes is not None:
        episodes, gt = episodes, None
    else:
        episodes = world_episodes
    eps = [e for e in episodes if subset_of(e.trajectory_id, subset)]
    if episode_filter is not None:
        eps = [e for e in eps if episode_filter(e)]
    if max_episodes > 0:
        eps = eps[:max_episodes]
    if not eps:
        raise ValueError(f"no episodes left in split {split!r} after subset={subset!r}")
    return make_env(c, sim=sim, episodes=eps, gt=gt, seed=seed, worker_id=worker_id, num_workers=num_workers)


def _build_graph_env(c: Any, *, subset: str, seed: int, episode_filter, max_episodes: int, worker_id: int,
                     num_workers: int) -> TopoNavEnv:
    from etp_rl.envs.mp3d_graph import load_graph_split, make_r2r_graph_env_from_config  # noqa: PLC0415

    eset, report = load_graph_split(c.split, source=c.graph.source, max_text_len=c.max_text_len, limit=c.graph.limit)
    log.info("r2r_graph %s: %s", c.split, report.summary())
    keep = [i for i, e in enumerate(eset.episodes) if subset_of(e.trajectory_id, subset)
            and (episode_filter is None or episode_filter(e))]
    if max_episodes > 0:
        keep = keep[:max_episodes]
    if not keep:
        raise ValueError(f"no episodes left in r2r_graph split {c.split!r} after subset={subset!r}")
    return make_r2r_graph_env_from_config(c, worker_id=worker_id, num_workers=num_workers, seed=seed,
                                          episodes=eset.subset(keep))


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
    progress: bool = True,
    desc: str = "eval",
) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Play every episode of a sequential-schedule env once; returns (mean metrics, per-episode rows).

    ``on_episode(row, env)`` runs right after each batch of episodes ends, while the env still holds their paths
    (``env.recorder``, row ``"_slot"``), e.g. to append a JSONL row or draw a picture.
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
                   **{k: float(final["metrics", k][i]) for k in METRIC_KEYS}}
            rows.append(row)
            if on_episode is not None:
                on_episode({**row, "_slot": i}, env)
    bar.close()
    if was_training:
        policy.train()
    summary = aggregate_rows(rows)
    return summary, rows


def aggregate_rows(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Unweighted mean over episodes of every metric (spec vlnce_conventions §4.4)."""
    if not rows:
        return {k: float("nan") for k in METRIC_KEYS} | {"num_episodes": 0}
    out = {k: sum(r[k] for r in rows) / len(rows) for k in METRIC_KEYS}
    out["num_episodes"] = len(rows)
    return out


def env_state(env: TopoNavEnv) -> dict[str, Any]:
    """The env's random and scheduling state between iterations (every slot is reset at an iteration start)."""
    s = env.scheduler
    return {"gen": env._gen.get_state(), "sched_gen": s._gen.get_state(), "order": s._order.clone(),
            "pos": s._pos, "counter": s._counter, "slot_resets": s._slot_resets.clone(),
            "group_draws": dict(s._group_draws)}


def load_env_state(env: TopoNavEnv, state: dict[str, Any]) -> None:
    s = env.scheduler
    env._gen.set_state(state["gen"])
    s._gen.set_state(state["sched_gen"])
    s._order, s._pos, s._counter = state["order"].clone(), state["pos"], state["counter"]
    s._slot_resets, s._group_draws = state["slot_resets"].clone(), dict(state["group_draws"])


def restore_training_state(ckpt: dict[str, Any] | None, optimizer, scheduler, env: TopoNavEnv) -> tuple[int, float]:
    """Restore optimiser, schedule, env stream and RNG from ``ckpt``; returns (next iteration, best score)."""
    from etp_rl.runtime import set_rng_state  # noqa: PLC0415

    if ckpt is None:
        return 0, float("-inf")
    optimizer.load_state_dict(ckpt["optimizer"])
    scheduler.load_state_dict(ckpt["scheduler"])
    load_env_state(env, ckpt["env_state"])
    set_rng_state(ckpt["rng"])
    return ckpt["iteration"], ckpt["best_score"]


def resume_or_init(ctx: RunContext, cfg: DictConfig, planner: ETPPlanner) -> dict[str, Any] | None:
    """On ``resume=true`` return this run's latest checkpoint; otherwise load ``init_from`` weights (if any)."""
    from etp_rl.runtime import latest_checkpoint  # noqa: PLC0415

    if ctx.resume:
        path = latest_checkpoint(ctx.run_dir / "checkpoints")
        if path is not None and path.name != "best.pt":
            ckpt = load_checkpoint(path)
            planner.load_state_dict(ckpt["model"])
            log.info("resuming %s from %s (iteration %d)", cfg.stage.name, path, ckpt["iteration"])
            return ckpt
        log.warning("resume=true but %s holds no checkpoint: starting from scratch", ctx.run_dir)
    if cfg.get("init_from"):
        load_planner_weights(planner, cfg.init_from)
    return None
