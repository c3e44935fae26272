"""``TopoNavEnv``: the topological VLN-CE environment as a batched TorchRL ``EnvBase`` (docs/architecture.md §4.6).

Description
    B agents (``batch_size=[B]``), each in its own episode. One step = one high-level decision: STOP or go to
    a ghost node of the agent's topological map. The low-level controller executes the decision in the
    simulator, the new pose becomes a visited node, the waypoint predictor adds candidates, and the next
    observation carries the whole graph (Markov: a step can be re-scored without its trajectory).

Action space
    ``action`` [B] int64, a node index (N = 1 + Nv + Ng, layout of ``envs/contract.py``): 0 = STOP,
    ``1 + Nv + g`` = ghost slot g. Only entries with ``action_mask`` True are legal; ``step`` raises
    ``ValueError`` naming the row on an illegal action (never a silent fix). With ``stop_rule="best_stop_node"``
    the action also carries ``stop_score`` [B] float (the policy's STOP probability at this step); on STOP the
    agent returns to the visited node with the highest saved score and stops there (reference rule, docs/reference.md §3).

Observation space (all ``[B, ...]``; ``dims = ObsDims``; Fr/Fd = featuriser sizes)

| key | shape | dtype | meaning |
|---|---|---|---|
| ``("instruction","input_ids")`` | [B,L] | int64 | bert-base-uncased ids, 0-padded |
| ``("instruction","attention_mask")`` | [B,L] | bool | real tokens |
| ``("instruction","task_id")`` | [B] | int64 | 1 R2R-style, 2 RxR-style, 3 augmented |
| ``("graph","rgb_feats")`` | [B,Nv,12,Fr] | float32 | RGB feature of each view of each visited node (0 pad) |
| ``("graph","depth_feats")`` | [B,Nv,12,Fd] | float32 | depth feature of each view |
| ``("graph","view_cand")`` | [B,Nv,12] | bool | the view had a waypoint candidate |
| ``("graph","ghost_obs")`` | [B,Ng,M,2] | int64 | (visited slot, view) observations of each ghost, −1 pad |
| ``("graph","node_uid")`` | [B,Nv] | int64 | id of each visited slot's panorama capture, unique in the process (0 pad) |
| ``("graph","pos_fts")`` | [B,N,7] | float32 | [sin h, cos h, sin e, cos e, d/30, d_graph/30, hops/10] |
| ``("graph","pair_dist")`` | [B,N,N] | float32 | graph distance / 30, STOP row/col and padding 0 |
| ``("graph","step_ids")`` | [B,N] | int64 | visit step (1-based) of visited nodes, else 0 |
| ``("graph","node_mask")`` | [B,N] | bool | real tokens, STOP included |
| ``("graph","current")`` | [B] | int64 | node index (1..Nv) of the current visited node (optional key) |
| ``action_mask`` | [B,N] | bool | legal actions: STOP and alive ghosts; STOP only at the last step |
| ``expert_action`` | [B] | int64 | expert's node index for this observation (0 when built with ``expert=False``) |
| ``episode_id`` | [B] | int64 | unique per trajectory: group_id·G + member; −1 = idle slot |
| ``group_id`` | [B] | int64 | unique per episode draw, shared by the G slots of a group; −1 idle |
| ``dataset_index`` | [B] | int64 | index of the episode in the split (optional key); −1 idle |
| ``("metrics", m)`` | [B] | float32 | episode metrics, valid where ``done`` (0 elsewhere; see ``METRIC_KEYS``) |

Rewards
    Sparse: 0 until ``done``, then the configured reward function of the finished episode
    (``"r2r"``: ``metrics.r2r_reward``, ``"rxr"``: ``metrics.rxr_reward``, ``"success"``: success at 3 m, or a
    callable ``f(path, lengths, dist_to_goal, info) -> [K]``).

Starting state
    Each reset draws the slot's next episode from the :class:`EpisodeScheduler` (sequential for evaluation,
    shuffled for training, group mode for GRPO), places the agent at the episode start and observes.

Episode end
    ``terminated`` when the agent takes STOP (or no ghost is left, where STOP is the only legal action);
    ``truncated`` when STOP was forced by the step limit ``max_steps`` (15 R2R / 25 RxR): the observation of
    decision ``max_steps`` allows STOP only. ``done = terminated | truncated``.

Idle slots (sequential mode, split exhausted) replay the worker's first episode with ids −1; drop them.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import time
from collections.abc import Callable, Iterator
from typing import Any, Literal

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from etp_rl.envs.contract import (
    ACTION_MASK, ATTENTION_MASK, DEPTH_FEATS, EPISODE_ID, EXPERT_ACTION, GHOST_OBS, GROUP_ID, INPUT_IDS,
    NODE_MASK, NODE_UID, PAIR_DIST, POS_FTS, RGB_FEATS, STEP_IDS, TASK_ID, VIEW_CAND, ObsDims,
)
from etp_rl.envs.episode_tensors import EpisodeSet
from etp_rl.envs.scheduler import EpisodeScheduler
from etp_rl.metrics import SUCCESS_DISTANCE, episode_metrics, r2r_reward, rxr_reward
from etp_rl.nav.controller import Controller, LowLevelController, PathRecorder
from etp_rl.nav.expert import Expert, SubgoalTracker
from etp_rl.nav.topo_map import TopoMap
from etp_rl.nav.waypoints.base import WaypointPredictor, candidate_world_positions
from etp_rl.perception.base import ViewFeaturizer, render_panorama
from etp_rl.sim.base import Simulator

__all__ = ["TopoNavEnv", "METRIC_KEYS", "CURRENT_NODE", "DATASET_INDEX", "STOP_SCORE"]

log = logging.getLogger(__name__)

CURRENT_NODE = ("graph", "current")
DATASET_INDEX = "dataset_index"
STOP_SCORE = "stop_score"
METRIC_KEYS = ("distance_to_goal", "success", "oracle_success", "oracle_navigation_error", "path_length", "spl",
               "ndtw", "sdtw", "collisions", "num_steps", "reward")
RewardFn = Callable[..., torch.Tensor]

_ENV_SERIAL = itertools.count()


def _uid_base() -> int:
    """High bits of this env's panorama ids: (process id, env serial), so ids of envs in one process, or
    of workers whose observations meet in one policy, never collide (31 bits are left for the count)."""
    return ((os.getpid() & 0x3FFFFF) << 41) | ((next(_ENV_SERIAL) & 0x3FF) << 31)


class TopoNavEnv(EnvBase):
    """Batched topological VLN-CE env (see the module docstring for spaces, rewards and episode end).

    Args:
        sim: a :class:`Simulator` with ``batch_size`` B.
        episodes: the split as an :class:`EpisodeSet`.
        featurizer: a :class:`ViewFeaturizer`.
        waypoint_predictor: a :class:`WaypointPredictor`.

    Keyword Args:
        dims: padded sizes (``rgb_dim``/``depth_dim`` are taken from the featuriser).
        max_steps: high-level step limit (15 R2R, 25 RxR); must be ≤ ``dims.max_visited``.
        schedule, group_size, worker_id, num_workers: episode scheduling (:class:`EpisodeScheduler`).
        seed: seeds the schedule, waypoint augmentation, tryout sides and ghost real-position sampling.
        back_algo: ``"teleport"`` (training: jump to the ghost's front node, heading 0) or ``"control"``
            (evaluation: walk the graph path hop by hop).
        tryout: tryout recovery when the simulator does not slide.
        waypoint_aug: sample each candidate inside its peak's sector (training).
        stop_rule: ``"in_place"`` or ``"best_stop_node"`` (reference; needs ``stop_score`` in the action).
        expert: the :class:`Expert`; default R2R mode, 1.5 m. ``False``: no expert; ``expert_action`` is 0.
        reward: ``"r2r"``, ``"rxr"``, ``"success"`` or a callable; reward_kwargs go to it.
        success_distance: evaluation success radius (3.0 m).
        max_path_len: low-level positions kept per episode.
        controller_factory: ``f(sim, recorder) -> controller`` replacing the FORWARD/TURN
            :class:`LowLevelController` (graph backends walk edges: ``etp_rl.nav.graph_controller``).
        map_backend: ``TopoMap`` implementation, ``"numba"`` (default) or ``"torch"`` (the same maps).
    """

    def __init__(
        self,
        sim: Simulator,
        episodes: EpisodeSet,
        featurizer: ViewFeaturizer,
        waypoint_predictor: WaypointPredictor,
        *,
        dims: ObsDims = ObsDims(),
        max_steps: int = 15,
        schedule: Literal["sequential", "shuffle"] = "shuffle",
        group_size: int = 1,
        worker_id: int = 0,
        num_workers: int = 1,
        seed: int = 0,
        back_algo: Literal["teleport", "control"] = "teleport",
        tryout: bool = True,
        waypoint_aug: bool = False,
        stop_rule: Literal["in_place", "best_stop_node"] = "in_place",
        expert: Expert | None | Literal[False] = None,
        reward: str | RewardFn = "r2r",
        reward_kwargs: dict | None = None,
        success_distance: float = SUCCESS_DISTANCE,
        max_path_len: int = 512,
        controller_factory: Callable[[Simulator, PathRecorder], Controller] | None = None,
        map_backend: str = "numba",
    ) -> None:
        B = sim.batch_size
        super().__init__(batch_size=torch.Size([B]), device="cpu")
        if max_steps > dims.max_visited:
            raise ValueError(f"max_steps={max_steps} needs dims.max_visited >= {max_steps} (got {dims.max_visited})")
        if back_algo not in ("teleport", "control"):
            raise ValueError(f"back_algo must be 'teleport' or 'control', got {back_algo!r}")
        if stop_rule not in ("in_place", "best_stop_node"):
            raise ValueError(f"stop_rule must be 'in_place' or 'best_stop_node', got {stop_rule!r}")
        if isinstance(reward, str) and reward not in ("r2r", "rxr", "success"):
            raise ValueError(f"reward must be 'r2r', 'rxr', 'success' or a callable, got {reward!r}")
        self.sim, self.episodes, self.featurizer, self.predictor = sim, episodes, featurizer, waypoint_predictor
        self.dims = ObsDims(dims.max_text_len, dims.max_visited, dims.max_ghosts, dims.max_ghost_obs,
                            featurizer.rgb_dim, featurizer.depth_dim)
        self.max_steps, self.back_algo, self.tryout, self.waypoint_aug = max_steps, back_algo, tryout, waypoint_aug
        self.stop_rule, self.success_distance = stop_rule, success_distance
        self.expert_enabled = expert is not False
        self.expert = expert if isinstance(expert, Expert) else Expert()
        self.reward_name = reward if isinstance(reward, str) else "callable"
        self.reward_fn = reward
        self.reward_kwargs = dict(reward_kwargs or {})
        self.group_size = group_size
        self.scheduler = EpisodeScheduler(len(episodes), B, mode=schedule, group_size=group_size, seed=seed,
                                          worker_id=worker_id, num_workers=num_workers)
        d = self.dims
        Nv, Ng, N = d.max_visited, d.max_ghosts, d.num_nodes
        self.map = TopoMap(B, Nv, Ng, d.max_ghost_obs, backend=map_backend)
        self.recorder = PathRecorder(B, max_path_len)
        self.controller = (controller_factory(sim, self.recorder) if controller_factory is not None
                           else LowLevelController(sim, self.recorder, tryout=tryout))
        self.subgoals = SubgoalTracker(B, episodes.ref.shape[1])
        self._gen = torch.Generator().manual_seed(seed)
        # per-slot episode state
        self.ep_index = torch.zeros(B, dtype=torch.long)  # dataset index actually played (idle: placeholder)
        # the ids the observation reports (-1 on idle slots): episode (instruction * G + member), group, dataset row
        self.episode_id = torch.full((B,), -1, dtype=torch.long)
        self.group_id = torch.full((B,), -1, dtype=torch.long)
        self.dataset_index = torch.full((B,), -1, dtype=torch.long)
        self.num_decisions = torch.zeros(B, dtype=torch.long)  # high-level decisions taken so far
        self.cur_node = torch.zeros(B, dtype=torch.long)  # visited slot of the current node
        self.rgb_buf = torch.zeros(B, Nv, 12, d.rgb_dim)
        self.depth_buf = torch.zeros(B, Nv, 12, d.depth_dim)
        self.uid_buf = torch.zeros(B, Nv, dtype=torch.long)  # NODE_UID: a fresh id per panorama capture
        self._uid_base, self._uid_next = _uid_base(), 1
        self.finished = torch.ones(B, dtype=torch.bool)
        self._scene_ids: list[str] = [episodes.scene_ids[0]] * B
        self._obs: TensorDict | None = None
        self._sim_placed = False
        self.timings: dict[str, float] = {k: 0.0 for k in
                                          ("render", "perception", "waypoints", "map", "controller", "expert",
                                           "metrics", "specs")}
        self._make_specs()

    @contextlib.contextmanager
    def _timed(self, part: str) -> Iterator[None]:
        """Add the wall time of the ``with`` block to ``timings[part]``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[part] += time.perf_counter() - t0

    # ------------------------------------------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        B, d = self.batch_size[0], self.dims
        Nv, Ng, N, M, L = d.max_visited, d.max_ghosts, d.num_nodes, d.max_ghost_obs, d.max_text_len
        b = lambda *s: Categorical(2, shape=(B, *s), dtype=torch.bool)  # noqa: E731
        i64 = lambda *s: Unbounded(shape=(B, *s), dtype=torch.int64)  # noqa: E731
        f32 = lambda *s: Unbounded(shape=(B, *s), dtype=torch.float32)  # noqa: E731
        self.observation_spec = Composite(
            instruction=Composite(input_ids=i64(L), attention_mask=b(L),
                                  task_id=Bounded(low=1, high=3, shape=(B,), dtype=torch.int64), shape=(B,)),
            graph=Composite(
                rgb_feats=f32(Nv, 12, d.rgb_dim), depth_feats=f32(Nv, 12, d.depth_dim), view_cand=b(Nv, 12),
                node_uid=i64(Nv),
                ghost_obs=Bounded(low=-1, high=max(Nv, 12) - 1, shape=(B, Ng, M, 2), dtype=torch.int64),
                pos_fts=f32(N, 7), pair_dist=Bounded(low=0.0, high=1.0, shape=(B, N, N), dtype=torch.float32),
                step_ids=Bounded(low=0, high=self.max_steps, shape=(B, N), dtype=torch.int64),
                node_mask=b(N), current=Bounded(low=1, high=Nv, shape=(B,), dtype=torch.int64), shape=(B,)),
            action_mask=b(N),
            expert_action=Categorical(N, shape=(B,), dtype=torch.int64),
            episode_id=i64(), group_id=i64(), dataset_index=i64(),
            metrics=Composite({k: f32() for k in METRIC_KEYS}, shape=(B,)),
            shape=(B,),
        )
        act = Categorical(N, shape=(B,), dtype=torch.int64)
        if self.stop_rule == "best_stop_node":
            self.full_action_spec = Composite(
                action=act, stop_score=Bounded(low=0.0, high=1.0, shape=(B,), dtype=torch.float32), shape=(B,))
        else:
            self.action_spec = act
        self.reward_spec = Unbounded(shape=(B, 1), dtype=torch.float32)
        self.done_spec = Composite(done=b(1), terminated=b(1), truncated=b(1), shape=(B,))

    @property
    def exhausted(self) -> bool:
        """Sequential schedule: every episode of this worker's share has been handed out."""
        return self.scheduler.exhausted

    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        """The env's random and scheduling state between iterations: its generator (waypoint augmentation,
        controller noise) and the scheduler's. Episode state is not included: every slot resets at an
        iteration start. (Replaces ``nn.Module.state_dict``: the env's modules, featurisers and waypoint
        predictors, are fixed during training and rebuilt from the config.)"""
        return {"gen": self._gen.get_state(), "scheduler": self.scheduler.state_dict()}

    def load_state_dict(self, state: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        self._gen.set_state(state["gen"])
        self.scheduler.load_state_dict(state["scheduler"])

    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self._gen = torch.Generator().manual_seed(seed)
        self.scheduler.seed_stream(seed)

    # ------------------------------------------------------------------------------------------------- reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        B = self.batch_size[0]
        if tensordict is not None and "_reset" in tensordict.keys():
            rows = tensordict["_reset"].reshape(B).clone()
        else:
            rows = torch.ones(B, dtype=torch.bool)
        if self._obs is None:
            rows[:] = True
        idx = rows.nonzero().squeeze(1)
        if idx.numel():
            self._start_episodes(idx)
        out = self._obs.clone()
        zeros = torch.zeros(B, 1, dtype=torch.bool)
        out.update({"done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()})
        return out

    def _start_episodes(self, idx: torch.Tensor) -> None:
        E = self.episodes
        ep, inst = self.scheduler.next_episodes(idx)
        idle = ep < 0
        played = torch.where(idle, self.scheduler.placeholder, ep)
        G = self.group_size
        member = idx % G
        self.episode_id[idx] = torch.where(idle, -1, inst * G + member)
        self.group_id[idx] = torch.where(idle, -1, inst)
        self.dataset_index[idx] = torch.where(idle, -1, ep)
        self.ep_index[idx] = played
        for j, e in zip(idx.tolist(), played.tolist()):
            self._scene_ids[j] = E.scene_ids[e]
        with self._timed("controller"):
            if self._sim_placed and hasattr(self.sim, "reset_agents"):  # optional partial reset of the backend
                self.sim.reset_agents(idx, [self._scene_ids[j] for j in idx.tolist()], E.start_pos[played],
                                      E.start_yaw[played])
            else:  # the Simulator ABC resets all B agents: pass the other agents' current state unchanged
                pos, yaw = self.sim.positions.clone(), self.sim.yaws.clone()
                pos[idx], yaw[idx] = E.start_pos[played], E.start_yaw[played]
                self.sim.reset(list(self._scene_ids), pos, yaw)
                self._sim_placed = True
        rows = torch.zeros(self.batch_size[0], dtype=torch.bool)
        rows[idx] = True
        self.map.reset(rows)
        self.recorder.reset(idx, self.sim.positions[idx])
        self.subgoals.reset(idx, E.ref[played], E.ref_len[played])
        self.num_decisions[idx] = 0
        self.rgb_buf[idx] = 0
        self.depth_buf[idx] = 0
        self.uid_buf[idx] = 0
        self.finished[idx] = False
        self._observe(idx, front=torch.full_like(idx, -1), start=True)

    # ------------------------------------------------------------------------------------------------ observe
    def _observe(self, idx: torch.Tensor, front: torch.Tensor, start: bool = False) -> None:
        """New visited node at the agents' poses, candidates into the map, refreshed observation rows ``idx``
        (``start``: the first node of new episodes)."""
        sim = self.sim
        with self._timed("render"):
            views = None
            if self.featurizer.needs_views or self.predictor.needs_views:
                views = render_panorama(sim, idx)
        with self._timed("perception"):
            rgb, depth = self.featurizer(sim, idx, views)
        with self._timed("waypoints"):
            cands = self.predictor(sim, idx, views, augment=self.waypoint_aug, generator=self._gen)
        with self._timed("map"):
            pos, yaw = sim.positions[idx], sim.yaws[idx]
            step = self.num_decisions[idx] + 1
            node = self.map.add_node(idx, pos, step, front)
            self.cur_node[idx] = node
            self.rgb_buf[idx, node] = rgb
            self.depth_buf[idx, node] = depth
            self.uid_buf[idx, node] = self._new_uids(idx.numel())  # a revisit re-captures: a new id
            cpos = cands.positions if cands.positions is not None else candidate_world_positions(
                pos, yaw, cands.angle_cc, cands.distance)
            self.map.add_candidates(idx, node, cpos, cands.view, cands.mask, generator=self._gen)
        self._refresh_obs(idx, node, start)

    def _refresh_obs(self, idx: torch.Tensor, node: torch.Tensor, start: bool) -> None:
        """Rebuild rows ``idx`` of the cached observation (graph features, masks, expert). Only ``start`` rows
        (new episodes) rewrite the per-episode keys and the whole feature rows; otherwise the features of the new
        visited slot ``node`` [K] are the only part of them that changed."""
        d = self.dims
        B, Nv = self.batch_size[0], d.max_visited
        with self._timed("map"):
            cur = self.cur_node[idx]
            dist = self.map.distances(idx)
            f = self.map.features(cur, self.sim.yaws[idx], dist, rows=idx)
        with self._timed("expert"):
            E = self.episodes
            ep = self.ep_index[idx]
            if self.expert_enabled:
                sg = self.subgoals.update(self.sim, idx) if self.expert.mode == "rxr" else None
                gpath = dist["vg"][torch.arange(idx.numel()), cur]  # [K,Ng] graph distance to each ghost
                e = self.expert(self.sim, idx, E.goal[ep], self.map.g_real[idx], self.map.g_alive[idx], gpath, sg)
            else:
                e = torch.zeros(idx.numel(), dtype=torch.long)
            last = self.num_decisions[idx] >= self.max_steps - 1  # decision max_steps: STOP only (forced stop)
            expert = torch.where((e > 0) & ~last, e + Nv, 0)
            amask = f["node_mask"].clone()
            amask[:, 1:1 + Nv] = False
            amask[:, 1 + Nv:] &= ~last[:, None]
        rows = {
            VIEW_CAND: self.map.view_cand[idx], GHOST_OBS: self.map.g_obs[idx],
            POS_FTS: f["pos_fts"], PAIR_DIST: f["pair_dist"], STEP_IDS: f["step_ids"], NODE_MASK: f["node_mask"],
            CURRENT_NODE: cur + 1, ACTION_MASK: amask, EXPERT_ACTION: expert,
        }
        if start or self._obs is None:
            rows.update({
                INPUT_IDS: E.input_ids[ep], ATTENTION_MASK: E.attention_mask[ep], TASK_ID: E.task_id[ep],
                RGB_FEATS: self.rgb_buf[idx], DEPTH_FEATS: self.depth_buf[idx], NODE_UID: self.uid_buf[idx],
                EPISODE_ID: self.episode_id[idx], GROUP_ID: self.group_id[idx], DATASET_INDEX: self.dataset_index[idx],
            })
        if self._obs is None:
            if idx.numel() != B:
                raise RuntimeError("the first observation must cover every row")
            rows.update({("metrics", k): torch.zeros(idx.numel()) for k in METRIC_KEYS})
            self._obs = TensorDict(rows, batch_size=[idx.numel()])
        else:  # write the rows into the cached tensors (a TensorDict row assignment costs ~10x more)
            obs = self._obs
            for k, v in rows.items():
                obs.get(k)[idx] = v
            if not start:
                obs.get(RGB_FEATS)[idx, node] = self.rgb_buf[idx, node]
                obs.get(DEPTH_FEATS)[idx, node] = self.depth_buf[idx, node]
                obs.get(NODE_UID)[idx, node] = self.uid_buf[idx, node]
            mt = obs.get("metrics")
            for k in METRIC_KEYS:
                mt.get(k)[idx] = 0.0
        self._update_action_mask(self._obs[ACTION_MASK])

    def _new_uids(self, k: int) -> torch.Tensor:
        """``k`` panorama ids never handed out before in this process (``_uid_base`` keeps envs apart)."""
        u = self._uid_base + torch.arange(self._uid_next, self._uid_next + k)
        self._uid_next += k
        return u

    def _update_action_mask(self, amask: torch.Tensor) -> None:
        spec = self.full_action_spec["action"]
        spec.update_mask(amask.clone())

    # -------------------------------------------------------------------------------------------------- step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        B = self.batch_size[0]
        d = self.dims
        Nv = d.max_visited
        action = tensordict["action"].reshape(B).long()
        stepping = tensordict.get("_step", None)
        stepping = torch.ones(B, dtype=torch.bool) if stepping is None else stepping.reshape(B).clone()
        stepping &= ~self.finished
        amask = self._obs[ACTION_MASK].clone()
        bad = stepping & ~amask.gather(1, action.clamp(0, d.num_nodes - 1)[:, None]).squeeze(1)
        bad |= stepping & ((action < 0) | (action >= d.num_nodes))
        if bool(bad.any()):
            r = int(bad.nonzero()[0])
            legal = amask[r].nonzero().flatten().tolist()
            raise ValueError(f"TopoNavEnv.step: illegal action {int(action[r])} in row {r} (episode_id "
                             f"{int(self.episode_id[r])}); legal actions there: {legal} (0 = STOP, ghosts from {1 + Nv})")
        if self.stop_rule == "best_stop_node":
            if STOP_SCORE not in tensordict.keys():
                raise KeyError("stop_rule='best_stop_node' needs the policy's STOP probability under 'stop_score' [B]")
            sc = tensordict[STOP_SCORE].reshape(B).float()
            rows = stepping.nonzero().squeeze(1)
            self.map.stop_score[rows, self.cur_node[rows]] = sc[rows]
        stop = stepping & (action == 0)
        move = stepping & (action > 0)
        reward = torch.zeros(B, 1)
        terminated = torch.zeros(B, 1, dtype=torch.bool)
        truncated = torch.zeros(B, 1, dtype=torch.bool)
        if bool(move.any()):
            with self._timed("controller"):
                mi = move.nonzero().squeeze(1)
                front = self._move_to_ghosts(mi, action[mi] - 1 - Nv)
            self.num_decisions[mi] += 1
            self._observe(mi, front)
        if bool(stop.any()):
            si = stop.nonzero().squeeze(1)
            with self._timed("controller"):
                if self.stop_rule == "best_stop_node":
                    self._return_to_best_stop_node(si)
            self.num_decisions[si] += 1
            had_ghost = amask[si, 1 + Nv:].any(1) | self._obs[NODE_MASK][si, 1 + Nv:].any(1)
            forced = (self.num_decisions[si] >= self.max_steps) & had_ghost
            with self._timed("metrics"):
                r = self._finish(si)
            reward[si, 0] = r
            truncated[si, 0] = forced
            terminated[si, 0] = ~forced
        out = self._obs.clone()
        out.update({"reward": reward, "done": terminated | truncated, "terminated": terminated,
                    "truncated": truncated})
        return out

    def _move_to_ghosts(self, idx: torch.Tensor, ghost: torch.Tensor) -> torch.Tensor:
        """Execute "go to ghost" for agents ``idx``; consumes the ghosts; returns the front nodes used [K]."""
        m = self.map
        gpos = m.ghost_pos[idx, ghost]  # [K,3]
        fd = (m.vis_pos[idx] - gpos[:, None]).norm(dim=-1)  # [K,Nv]
        fd = torch.where(m.g_front[idx, ghost], fd, float("inf"))
        front = fd.argmin(1)  # the ghost's nearest front
        cur = self.cur_node[idx]
        away = front != cur
        if self.back_algo == "teleport":
            if bool(away.any()):
                ia = idx[away]
                self.controller.teleport(ia, m.vis_pos[ia, front[away]], torch.zeros(ia.numel()))
            self.controller.single_step_control(idx, gpos, self._gen)
        else:
            path, counts = self._graph_paths(idx, cur, front)
            targets = torch.cat([path, torch.zeros_like(path[:, :1])], 1)
            targets[torch.arange(idx.numel()), counts] = gpos
            self.controller.go_to(idx, targets, counts + 1, self._gen)
        m.consume(idx, ghost)
        return front

    def _graph_paths(self, idx: torch.Tensor, src: torch.Tensor, dst: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """Visited-node positions on the shortest path src→dst (src excluded) [K,Nv,3] and their counts [K]."""
        m = self.map
        sp = m.distances()["sp"][idx]  # [K,Nv,Nv]
        adj = m.adj[idx]
        K, Nv = idx.numel(), m.Nv
        k = torch.arange(K)
        path = torch.zeros(K, Nv, 3)
        counts = torch.zeros(K, dtype=torch.long)
        node = src.clone()
        for _ in range(Nv):  # hops along the path (batched over K), not a loop over nodes of a map
            todo = node != dst
            if not bool(todo.any()):
                break
            via = adj[k, node] + sp[k, :, dst]  # [K,Nv] next hop n minimising w(node,n) + sp(n,dst)
            via[k, node] = float("inf")
            nxt = via.argmin(1)
            nxt = torch.where(todo, nxt, node)
            path[k[todo], counts[todo]] = m.vis_pos[idx[todo], nxt[todo]]
            counts += todo.long()
            node = nxt
        return path, counts

    def _return_to_best_stop_node(self, idx: torch.Tensor) -> None:
        m = self.map
        sc = m.stop_score[idx]
        best = sc.argmax(1)
        cur = self.cur_node[idx]
        away = best != cur
        if not bool(away.any()):
            return
        ia, b = idx[away], best[away]
        if self.back_algo == "teleport":
            self.controller.teleport(ia, m.vis_pos[ia, b], self.sim.yaws[ia])
        else:
            path, counts = self._graph_paths(ia, cur[away], b)
            self.controller.go_to(ia, path, counts, self._gen)
        self.cur_node[ia] = b

    def _finish(self, idx: torch.Tensor) -> torch.Tensor:
        """Metrics and reward of the episodes of ``idx`` that just ended; returns rewards [K]."""
        E, rec = self.episodes, self.recorder
        self.finished[idx] = True
        ep = self.ep_index[idx]
        T = int(rec.lengths[idx].max())
        path, lengths = rec.path[idx, :T], rec.lengths[idx]
        dist = self.sim.geodesic_distance(idx, path, E.goal[ep])  # [K,T]
        shortest = E.shortest[ep]
        shortest = torch.where(torch.isnan(shortest), dist[:, 0], shortest)
        ref, ref_len = E.ref[ep], E.ref_len[ep]
        out = episode_metrics(path, lengths, dist_to_goal=dist, ref=ref, ref_lengths=ref_len,
                              shortest_path_length=shortest, collision_count=rec.collisions[idx],
                              success_distance=self.success_distance)
        if self.reward_name == "r2r":
            r = r2r_reward(path, lengths, dist, **self.reward_kwargs)
        elif self.reward_name == "rxr":
            fwd = E.forward_steps[ep]
            fwd = torch.where(fwd < 0, (shortest / 0.25).round().long(), fwd)
            r = rxr_reward(path, lengths, dist, ref, ref_len, fwd, **self.reward_kwargs)
        elif self.reward_name == "success":
            r = out["success"].float()
        else:
            r = self.reward_fn(path, lengths, dist, {"episodes": ep, "metrics": out, **self.reward_kwargs})
        out["num_steps"] = self.num_decisions[idx].float()
        out["reward"] = r.float()
        mt = self._obs["metrics"]
        for k in METRIC_KEYS:
            mt[k][idx] = out[k].float() if k in out else torch.zeros(idx.numel())
        return r.float()
