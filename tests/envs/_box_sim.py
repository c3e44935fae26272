"""A tiny analytic test world: one empty rectangular room (or several side by side), for tests only.

Implements the ``Simulator`` ABC exactly enough for the nav/env tests before (and independently of) HouseSim:
z-depth of walls (floor to ``ceiling_m``), floor and ceiling by closed-form ray casting, colour by surface,
collision against the walls inflated by the agent radius (sliding = clamp), geodesic = Euclidean (the room is
convex). Scene id "box_W_D" is a W x D metre room spanning x in [0, W], z in [-D, 0].
"""

from __future__ import annotations

import math

import torch

from etp_rl.data.episode import Goal, Instruction, VLNEpisode
from etp_rl.sim.base import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, SimSettings, Simulator


def _room(scene: str) -> tuple[float, float]:
    _, w, d = scene.split("_")
    return float(w), float(d)


class BoxSim(Simulator):
    def __init__(self, batch_size: int, settings: SimSettings = SimSettings(image_size=32), ceiling_m: float = 2.5):
        self.settings, self.batch_size, self.ceiling_m = settings, batch_size, ceiling_m
        self._pos = torch.zeros(batch_size, 3)
        self._yaw = torch.zeros(batch_size)
        self._size = torch.ones(batch_size, 2) * 10
        self.num_resets = 0

    # state
    @property
    def positions(self) -> torch.Tensor:
        return self._pos.clone()

    @property
    def yaws(self) -> torch.Tensor:
        return self._yaw.clone()

    def reset(self, scene_ids, positions, yaws) -> None:
        self.num_resets += 1
        self._size = torch.tensor([_room(s) for s in scene_ids], dtype=torch.float32)
        self._pos = positions.clone().float()
        self._yaw = yaws.clone().float()

    def teleport(self, idx, positions, yaws) -> None:
        self._pos[idx] = positions.float()
        self._yaw[idx] = yaws.float()

    def _bounds(self, idx):
        r = self.settings.agent_radius_m
        lo = torch.stack([torch.full_like(self._size[idx, 0], r), -self._size[idx, 1] + r], -1)
        hi = torch.stack([self._size[idx, 0] - r, torch.full_like(self._size[idx, 0], -r)], -1)
        return lo, hi

    def step(self, idx, actions) -> torch.Tensor:
        s = self.settings
        col = torch.zeros(idx.numel(), dtype=torch.bool)
        turn = math.radians(s.turn_angle_deg)
        self._yaw[idx] = torch.remainder(self._yaw[idx] + turn * (actions == TURN_LEFT) - turn * (actions == TURN_RIGHT),
                                         2 * math.pi)
        fw = actions == MOVE_FORWARD
        if bool(fw.any()):
            i = idx[fw]
            y = self._yaw[i]
            new = self._pos[i].clone()
            new[:, 0] -= s.forward_step_m * torch.sin(y)
            new[:, 2] -= s.forward_step_m * torch.cos(y)
            lo, hi = self._bounds(i)
            xz = new[:, [0, 2]]
            clamped = torch.maximum(torch.minimum(xz, hi), lo)
            hit = (clamped != xz).any(1)
            if s.allow_sliding:
                new[:, 0], new[:, 2] = clamped[:, 0], clamped[:, 1]
            else:
                new = torch.where(hit[:, None], self._pos[i], new)
            self._pos[i] = new
            col[fw] = hit
        return col

    def panorama(self, idx):
        s = self.settings
        K, H = idx.numel(), s.image_size
        f = (H / 2) / math.tan(math.radians(s.hfov_deg) / 2)
        xc = (torch.arange(H) + 0.5 - H / 2) / f
        yc = (torch.arange(H) + 0.5 - H / 2) / f
        views = torch.arange(12)
        yaw = self._yaw[idx][:, None, None] + views[None, :, None] * math.pi / 6 - torch.atan(xc)[None, None]
        dx, dz = -torch.sin(yaw), -torch.cos(yaw)  # [K,12,W] horizontal ray directions
        x0, z0 = self._pos[idx, 0][:, None, None], self._pos[idx, 2][:, None, None]
        W_, D_ = self._size[idx, 0][:, None, None], self._size[idx, 1][:, None, None]
        inf = torch.full_like(dx, float("inf"))
        tx = torch.where(dx > 1e-9, (W_ - x0) / dx, torch.where(dx < -1e-9, (0 - x0) / dx, inf))
        tz = torch.where(dz > 1e-9, (0 - z0) / dz, torch.where(dz < -1e-9, (-D_ - z0) / dz, inf))
        r = torch.minimum(tx, tz)  # horizontal range to the wall
        wall_id = torch.where(tx < tz, torch.where(dx > 0, 0, 1), torch.where(dz > 0, 2, 3))
        zw = r / torch.sqrt(1 + xc * xc)  # z-depth of the wall hit
        zw = zw[:, :, None, :].expand(K, 12, H, H)
        ycc = yc[:, None]
        zf = torch.where(ycc > 1e-9, s.sensor_height_m / ycc.clamp_min(1e-9), torch.tensor(float("inf")))
        zc = torch.where(ycc < -1e-9, (self.ceiling_m - s.sensor_height_m) / (-ycc).clamp_min(1e-9),
                         torch.tensor(float("inf")))
        depth = torch.minimum(zw, torch.minimum(zf, zc).expand(H, H))
        surface = torch.where(depth == zw, wall_id[:, :, None, :].expand(K, 12, H, H),
                              torch.where(ycc > 0, 4, 5).expand(K, 12, H, H))
        palette = torch.tensor([[200, 50, 50], [50, 200, 50], [50, 50, 200], [200, 200, 50], [120, 90, 60],
                                [230, 230, 230]], dtype=torch.uint8)
        rgb = palette[surface].permute(0, 1, 4, 2, 3).contiguous()
        depth = depth.clamp(s.depth_min_m, s.depth_max_m)[:, :, None]
        return rgb, depth

    def geodesic_distance(self, idx, points, goal) -> torch.Tensor:
        return (points - goal[:, None]).norm(dim=-1)

    def shortest_path(self, idx, a, b) -> torch.Tensor:
        return torch.stack([a, b])


def box_episodes(n: int, seed: int = 0, scene: str = "box_10_8", min_dist: float = 4.0) -> list[VLNEpisode]:
    """``n`` random episodes in a box room: start and goal >= ``min_dist`` apart, 1 m from the walls."""
    g = torch.Generator().manual_seed(seed)
    w, d = _room(scene)
    eps = []
    while len(eps) < n:
        p = torch.rand(2, 2, generator=g) * torch.tensor([w - 2, d - 2]) + torch.tensor([1.0, 1.0])
        if (p[0] - p[1]).norm() < min_dist:
            continue
        yaw = float(torch.rand(1, generator=g)) * 2 * math.pi
        s = (float(p[0, 0]), 0.0, -float(p[0, 1]))
        e = (float(p[1, 0]), 0.0, -float(p[1, 1]))
        eps.append(VLNEpisode(
            episode_id=len(eps), trajectory_id=len(eps), scene_id=scene, start_position=s,
            start_rotation=(0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)),
            instruction=Instruction(f"walk to the point number {len(eps)} in the room"),
            goals=(Goal(e, 3.0),), reference_path=(s, e), info={"geodesic_distance": float((p[0] - p[1]).norm())},
        ))
    return eps


def simple_tokenizer(texts, max_len):
    """Deterministic stand-in tokenizer for tests (no transformers load)."""
    ids = torch.zeros(len(texts), max_len, dtype=torch.long)
    for i, t in enumerate(texts):
        toks = [101] + [1000 + sum(map(ord, w)) % 20000 for w in t.split()][: max_len - 2] + [102]
        ids[i, : len(toks)] = torch.tensor(toks)
    return ids, ids > 0
