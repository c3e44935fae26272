"""Episode scheduling for TopoNavEnv: which dataset episode each slot plays at each reset.

TorchRL collectors and ``rollout`` auto-reset with only ``"_reset"`` (reset kwargs are stripped), so the env
picks episodes itself (docs/architecture.md §4.6).

* ``mode="sequential"`` (evaluation): worker w of W plays dataset indices w, w+W, w+2W, ... in order, each
  exactly once across all workers; afterwards ``next_episodes`` returns −1 (the env marks such slots idle).
* ``mode="shuffle"`` (training): an endless stream of seeded permutations of the worker's share.

Group mode (``group_size`` G): slot s belongs to group s // G; the k-th reset of every slot of a group gets the
k-th episode drawn for that group, so G rollouts of one episode run side by side even when the slots reset at
different times. Each draw has a globally unique ``instance id`` ``= worker_id·2^40 + counter``; the env
exposes it as ``group_id`` and ``episode_id = group_id·G + member``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import torch

__all__ = ["EpisodeScheduler", "WORKER_ID_STRIDE"]

WORKER_ID_STRIDE = 1 << 40


class EpisodeScheduler:
    """Assigns dataset indices to resetting slots (see module docstring).

    Args:
        num_episodes: size of the dataset split.
        num_slots: B. Must be a multiple of ``group_size``.
        mode: ``"sequential"`` or ``"shuffle"``.
        group_size: G.
        seed: permutation seed (shuffle mode).
        worker_id, num_workers: this env's share of the split and its id-space.
    """

    def __init__(self, num_episodes: int, num_slots: int, *, mode: Literal["sequential", "shuffle"] = "shuffle",
                 group_size: int = 1, seed: int = 0, worker_id: int = 0, num_workers: int = 1) -> None:
        if mode not in ("sequential", "shuffle"):
            raise ValueError(f"schedule mode must be 'sequential' or 'shuffle', got {mode!r}")
        if group_size < 1 or num_slots % group_size:
            raise ValueError(f"batch size {num_slots} must be a multiple of group_size {group_size}")
        if not 0 <= worker_id < num_workers:
            raise ValueError(f"worker_id {worker_id} not in [0, num_workers={num_workers})")
        self.share = torch.arange(worker_id, num_episodes, num_workers)
        self.placeholder = int(self.share[0]) if self.share.numel() else 0  # what an idle slot holds (masked)
        if mode == "shuffle" and self.share.numel() == 0:
            raise ValueError(f"worker {worker_id} of {num_workers} has no episodes (split has {num_episodes})")
        self.mode, self.G, self.num_slots = mode, group_size, num_slots
        self.worker_id, self.seed = worker_id, seed
        self.seed_stream(seed)

    def seed_stream(self, seed: int) -> None:
        """Restart the schedule from the beginning with ``seed``."""
        self.seed = seed
        self._gen = torch.Generator().manual_seed(seed * 1_000_003 + self.worker_id)
        self._order = self._new_order()
        self._pos = 0
        self._counter = 0
        self._slot_resets = torch.zeros(self.num_slots, dtype=torch.long)
        self._group_draws: dict[tuple[int, int], tuple[int, int]] = {}  # (group, k) -> (dataset idx, instance)

    def exclude(self, dataset_indices: Sequence[int]) -> None:
        """Never hand out these dataset indices (a resumed evaluation skips the episodes it already has); the
        others keep their dataset index. Restarts the schedule with the current seed."""
        drop = torch.as_tensor(list(dataset_indices), dtype=torch.long)
        self.share = self.share[~torch.isin(self.share, drop)]
        if self.mode == "shuffle" and self.share.numel() == 0:
            raise ValueError(f"worker {self.worker_id} has no episodes left after excluding {drop.numel()}")
        self.seed_stream(self.seed)

    def state_dict(self) -> dict[str, Any]:
        """The schedule's position and random state (what a resumed run needs to continue the same stream)."""
        return {"gen": self._gen.get_state(), "order": self._order.clone(), "pos": self._pos,
                "counter": self._counter, "slot_resets": self._slot_resets.clone(),
                "group_draws": dict(self._group_draws)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._gen.set_state(state["gen"])
        self._order, self._pos, self._counter = state["order"].clone(), int(state["pos"]), int(state["counter"])
        self._slot_resets, self._group_draws = state["slot_resets"].clone(), dict(state["group_draws"])

    def _new_order(self) -> torch.Tensor:
        if self.mode == "sequential":
            return self.share
        return self.share[torch.randperm(self.share.numel(), generator=self._gen)]

    def _draw(self) -> tuple[int, int]:
        if self._pos >= self._order.numel():
            if self.mode == "sequential":
                return -1, -1
            self._order, self._pos = self._new_order(), 0
        ep = int(self._order[self._pos])
        self._pos += 1
        inst = self.worker_id * WORKER_ID_STRIDE + self._counter
        self._counter += 1
        return ep, inst

    @property
    def exhausted(self) -> bool:
        """Sequential mode: every episode of the share has been handed out."""
        return self.mode == "sequential" and self._pos >= self._order.numel()

    def next_episodes(self, slots: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Dataset indices [K] and instance ids [K] for resetting ``slots`` [K] (−1 when none is left)."""
        eps, ids = [], []
        for s in slots.tolist():  # K resets per call: bookkeeping only, not a hot path
            g, k = s // self.G, int(self._slot_resets[s])
            self._slot_resets[s] += 1
            key = (g, k)
            if key not in self._group_draws:
                self._group_draws[key] = self._draw()
            ep, inst = self._group_draws[key]
            members_done = int((self._slot_resets[g * self.G:(g + 1) * self.G] > k).sum())
            if members_done == self.G:
                del self._group_draws[key]
            eps.append(ep)
            ids.append(inst)
        return torch.tensor(eps, dtype=torch.long), torch.tensor(ids, dtype=torch.long)
