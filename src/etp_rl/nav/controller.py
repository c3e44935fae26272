"""Low-level controller: executes a high-level move with the simulator's FORWARD/TURN actions (docs/reference.md §4).

``single_step_control(target)``: turn toward the target (relative angle rounded to the turn unit; left when in
(0°, 180°], else right), then ⌊d_xz / 0.25⌋ forward steps. ``go_to`` runs it over a list of targets per agent
(the graph path to the front node, then the ghost), batched over agents: every ``sim.step`` call carries all
agents that still have an action to take. Tryout (only when sliding is off and ``tryout`` is on): a forward
step that collides ends the straight run; with steps left the agent turns ±90° (side at random) and tries up
to 6 headings (90, 60, 30, −30, −60, −90 relative to the original direction, or reversed), one step each;
at the first that moves it turns back to the original direction and spends the remaining steps.

Every position change is recorded by a :class:`PathRecorder` (the dense low-level path the metrics need).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import torch

from etp_rl.sim.base import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, Simulator

__all__ = ["Controller", "PathRecorder", "LowLevelController", "turn_plan"]


class PathRecorder:
    """Per-agent low-level positions ``path`` [B,T,3] with ``lengths`` [B], ``collided`` [B,T], ``collisions`` [B].

    A position is appended only when it differs from the last one (docs/reference.md §4). When a path is full the last slot
    is overwritten (``overflowed`` counts it), so metrics still see the final position.
    ``collisions`` counts every collided low-level step, as Habitat's ``Collisions`` measure does (one per step
    with ``previous_step_collided``): a step that slides along a wall, and each of several blocked steps in a row,
    at the start position too. ``collided[b, t]`` only flags the positions where a collided step ended.
    """

    def __init__(self, batch_size: int, max_len: int = 512) -> None:
        self.path = torch.zeros(batch_size, max_len, 3)
        self.collided = torch.zeros(batch_size, max_len, dtype=torch.bool)
        self.collisions = torch.zeros(batch_size, dtype=torch.long)
        self.lengths = torch.zeros(batch_size, dtype=torch.long)
        self.overflowed = torch.zeros(batch_size, dtype=torch.long)
        self.max_len = max_len

    def reset(self, idx: torch.Tensor, pos: torch.Tensor) -> None:
        """Start the paths of agents ``idx`` [K] at ``pos`` [K,3]."""
        self.path[idx] = 0
        self.collided[idx] = False
        self.collisions[idx] = 0
        self.path[idx, 0] = pos
        self.lengths[idx] = 1
        self.overflowed[idx] = 0

    def record(self, idx: torch.Tensor, pos: torch.Tensor, collided: torch.Tensor | None = None) -> None:
        """Append ``pos`` [K,3] for agents ``idx`` where it moved by more than 1 mm; ``collided`` [K]: the step
        that led there collided (counted in ``collisions`` whether or not the agent moved)."""
        last = self.path[idx, self.lengths[idx] - 1]
        moved = (pos - last).norm(dim=-1) > 1e-3
        if collided is not None:
            self.collisions.index_add_(0, idx, collided.long())
            col = collided & ~moved
            if bool(col.any()):
                self.collided[idx[col], self.lengths[idx[col]] - 1] = True
        if not bool(moved.any()):
            return
        i = idx[moved]
        full = self.lengths[i] >= self.max_len
        self.overflowed[i] += full.long()
        slot = self.lengths[i].clamp_max(self.max_len - 1)
        self.path[i, slot] = pos[moved]
        if collided is not None:
            self.collided[i, slot] = collided[moved]
        self.lengths[i] = (slot + 1).clamp_max(self.max_len)


    def record_segments(self, idx: torch.Tensor, a: torch.Tensor, b: torch.Tensor, n: torch.Tensor) -> None:
        """Record the points ``a + (s/n)(b − a)``, s = 1..n, of straight segments ``a``→``b`` [K,3] (``n`` [K] ≥ 1).

        Same result as calling :meth:`record` once per s (batched over the agents that have an s-th point);
        done in one write for the agents whose points all move by > 1 mm and fit the path, the rest point by point.
        """
        if not idx.numel():
            return
        S = int(n.max())
        s = torch.arange(1, S + 1, dtype=torch.float32)
        t = (n.float().reciprocal()[:, None] * s[None]).clamp(max=1.0)[..., None]  # what `s / n` computes
        pts = a[:, None] + t * (b - a)[:, None]  # [K,S,3]
        valid = s[None] <= n[:, None]
        last = self.path[idx, self.lengths[idx] - 1]
        prev = torch.cat([last[:, None], pts[:, :-1]], 1)
        moved = (pts - prev).norm(dim=-1) > 1e-3
        bulk = (moved | ~valid).all(1) & (self.lengths[idx] + n <= self.max_len)
        if bool(bulk.any()):
            k, j = (valid & bulk[:, None]).nonzero(as_tuple=True)
            i = idx[k]
            self.path[i, self.lengths[i] + j] = pts[k, j]
            self.lengths[idx[bulk]] += n[bulk]
        rest = ~bulk
        if bool(rest.any()):
            ir, pr, nr = idx[rest], pts[rest], n[rest]
            for j in range(int(nr.max())):
                act = nr > j
                self.record(ir[act], pr[act, j])


def turn_plan(pos: torch.Tensor, yaw: torch.Tensor, target: torch.Tensor, turn_deg: float, step_m: float
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(n_turns [K], turn action [K] (LEFT/RIGHT), n_forward [K]) to reach ``target`` [K,3] from ``pos``/``yaw``."""
    d = target - pos
    yaw_t = torch.atan2(-d[:, 0], -d[:, 2])
    rel = torch.rad2deg(torch.remainder(yaw_t - yaw, 2 * math.pi))  # counter-clockwise, [0, 360)
    rel = torch.round(rel / turn_deg) * turn_deg
    left = (rel > 0) & (rel <= 180)
    n_turn = torch.where(left, rel / turn_deg, torch.remainder(360 - rel, 360) / turn_deg).round().long()
    act = torch.where(left, TURN_LEFT, TURN_RIGHT)
    dxz = d[:, [0, 2]].norm(dim=-1)
    n_fwd = torch.floor(dxz / step_m + 1e-6).long()
    return n_turn, act, n_fwd


class Controller(ABC):
    """What ``TopoNavEnv`` asks of a controller: one high-level move per agent (``single_step_control``), a list
    of them (``go_to``, shared by every controller) and a teleport; ``num_low_level_steps`` counts the work."""

    num_low_level_steps: int

    @abstractmethod
    def single_step_control(self, idx: torch.Tensor, target: torch.Tensor,
                            generator: torch.Generator | None = None) -> None:
        """Move agents ``idx`` [K] to ``target`` [K,3]."""

    @abstractmethod
    def teleport(self, idx: torch.Tensor, pos: torch.Tensor, yaw: torch.Tensor) -> None:
        """Put agents ``idx`` at ``pos`` [K,3] facing ``yaw`` [K]; the jump is recorded as one segment."""

    def go_to(self, idx: torch.Tensor, targets: torch.Tensor, counts: torch.Tensor,
              generator: torch.Generator | None = None) -> None:
        """Visit ``targets`` [K,S,3] in order (first ``counts`` [K] of them) with ``single_step_control``."""
        for s in range(int(counts.max()) if counts.numel() else 0):
            a = counts > s
            self.single_step_control(idx[a], targets[a, s], generator)


class LowLevelController(Controller):
    """Batched rotate-then-forward execution on a :class:`Simulator`.

    Args:
        sim: the simulator.
        recorder: receives every position change.
        tryout: use the tryout recovery (only effective when ``sim.settings.allow_sliding`` is False).
    """

    def __init__(self, sim: Simulator, recorder: PathRecorder, *, tryout: bool = True) -> None:
        self.sim, self.recorder, self.tryout = sim, recorder, tryout
        self.num_low_level_steps = 0

    def _step(self, idx: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        col = self.sim.step(idx, actions)
        self.num_low_level_steps += int(idx.numel())
        return col

    def single_step_control(self, idx: torch.Tensor, target: torch.Tensor,
                            generator: torch.Generator | None = None) -> None:
        """Turn toward ``target`` [K,3] and walk ⌊d/0.25⌋ steps, for agents ``idx`` [K]."""
        s = self.sim.settings
        pos, yaw = self.sim.positions[idx], self.sim.yaws[idx]
        n_turn, act, n_fwd = turn_plan(pos, yaw, target, s.turn_angle_deg, s.forward_step_m)
        turn_steps = getattr(self.sim, "turn_steps", None)  # optional batched turns (HouseSim): same yaws
        if turn_steps is not None:
            turn_steps(idx, n_turn, act)
            self.num_low_level_steps += int(n_turn.sum())
        else:
            for t in range(int(n_turn.max()) if n_turn.numel() else 0):
                a = n_turn > t
                self._step(idx[a], act[a])
        use_tryout = self.tryout and not s.allow_sliding
        remaining = n_fwd.clone()
        blocked = torch.zeros_like(remaining, dtype=torch.bool)
        for _ in range(int(n_fwd.max()) if n_fwd.numel() else 0):
            a = (remaining > 0) & ~blocked
            if not bool(a.any()):
                break
            ia = idx[a]
            col = self._step(ia, torch.full_like(ia, MOVE_FORWARD))
            self.recorder.record(ia, self.sim.positions[ia], col)
            remaining[a] -= 1
            if use_tryout:
                blocked[a] = col
        if use_tryout:
            for j in (blocked & (remaining > 0)).nonzero().flatten().tolist():  # rare: sliding off + collision
                self._tryout(idx[j:j + 1], int(remaining[j]), generator)

    def _tryout(self, i: torch.Tensor, remaining: int, generator: torch.Generator | None) -> None:
        """Tryout recovery for one agent ``i`` [1] with ``remaining`` forward steps (docs/reference.md §4)."""
        unit = self.sim.settings.turn_angle_deg
        left_first = bool(torch.rand(1, generator=generator) < 0.5)
        offsets = [90, 60, 30, -30, -60, -90]
        if not left_first:
            offsets = offsets[::-1]
        cur = 0.0  # current offset from the original direction, degrees (positive = left)
        moved = False
        for off in offsets:
            delta = off - cur
            n = int(round(abs(delta) / unit))
            act = TURN_LEFT if delta > 0 else TURN_RIGHT
            for _ in range(n):
                self._step(i, torch.tensor([act]))
            cur = off
            before = self.sim.positions[i].clone()
            col = self._step(i, torch.tensor([MOVE_FORWARD]))
            self.recorder.record(i, self.sim.positions[i], col)
            if (self.sim.positions[i] - before).norm() > 1e-3:
                moved = True
                remaining -= 1
                break
        # turn back to the original direction
        n = int(round(abs(cur) / unit))
        act = TURN_RIGHT if cur > 0 else TURN_LEFT
        for _ in range(n):
            self._step(i, torch.tensor([act]))
        if not moved:
            return
        for _ in range(remaining):
            col = self._step(i, torch.tensor([MOVE_FORWARD]))
            self.recorder.record(i, self.sim.positions[i], col)
            if bool(col.any()):
                break

    def teleport(self, idx: torch.Tensor, pos: torch.Tensor, yaw: torch.Tensor) -> None:
        """Teleport (training's ``back_algo=teleport``); the jump is recorded as one straight segment."""
        self.sim.teleport(idx, pos, yaw)
        self.recorder.record(idx, self.sim.positions[idx])
