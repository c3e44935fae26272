from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import torch

from etp_rl.metrics import episode_metrics
from etp_rl.nav.controller import LowLevelController, PathRecorder, turn_plan
from etp_rl.nav.expert import Expert, SubgoalTracker
from etp_rl.sim.base import TURN_LEFT, TURN_RIGHT, SimSettings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "envs"))
from _box_sim import BoxSim  # noqa: E402


def test_turn_plan_known_answers():
    pos = torch.zeros(3, 3)
    yaw = torch.zeros(3)
    tgt = torch.tensor([[-1.0, 0, 0], [1.0, 0, 0], [0, 0, -2.6]])  # left 90, right 90, straight
    n, act, f = turn_plan(pos, yaw, tgt, 15.0, 0.25)
    assert n.tolist() == [6, 6, 0] and act[:2].tolist() == [TURN_LEFT, TURN_RIGHT] and f.tolist() == [4, 4, 10]


def test_single_step_control_reaches_target_and_records():
    sim = BoxSim(2)
    sim.reset(["box_10_8"] * 2, torch.tensor([[5.0, 0, -4], [5.0, 0, -4]]), torch.zeros(2))
    rec = PathRecorder(2)
    rec.reset(torch.arange(2), sim.positions)
    ctl = LowLevelController(sim, rec)
    tgt = torch.tensor([[7.0, 0, -6], [5.0, 0, -1.5]])
    ctl.single_step_control(torch.arange(2), tgt)
    assert ((sim.positions - tgt)[:, [0, 2]].norm(dim=-1) < 0.45).all()  # 15-deg rounding + floor(d/0.25)
    assert rec.lengths.tolist() == [12, 11]  # start + one point per forward step


def test_sliding_off_tryout_moves_along_wall():
    s = SimSettings(image_size=16, allow_sliding=False)
    sim = BoxSim(1, s)
    sim.reset(["box_10_8"], torch.tensor([[5.0, 0, -0.5]]), torch.zeros(1))
    rec = PathRecorder(1)
    rec.reset(torch.arange(1), sim.positions)
    tgt = torch.tensor([[5.0 + 1.5, 0, 0.5]])  # behind-right, beyond the z=0 wall: blocked after ~2 steps
    LowLevelController(sim, rec, tryout=False).single_step_control(torch.arange(1), tgt)
    stuck = sim.positions.clone()
    sim.reset(["box_10_8"], torch.tensor([[5.0, 0, -0.5]]), torch.zeros(1))
    rec.reset(torch.arange(1), sim.positions)
    LowLevelController(sim, rec, tryout=True).single_step_control(torch.arange(1), tgt, torch.Generator().manual_seed(1))
    assert (sim.positions - stuck).norm() > 0.2  # tryout found a free heading and used the remaining steps


def test_expert_stop_and_nearest_ghost():
    sim = BoxSim(2)
    sim.reset(["box_10_8"] * 2, torch.tensor([[5.0, 0, -4], [1.0, 0, -1]]), torch.zeros(2))
    goal = torch.tensor([[5.0, 0, -5], [8.0, 0, -6]])
    gr = torch.tensor([[[0.0, 0, 0], [9, 0, -7], [7, 0, -6]]]).repeat(2, 1, 1)
    alive = torch.tensor([[True, True, False], [True, True, True]])
    a = Expert()(sim, torch.arange(2), goal, gr, alive)
    assert a.tolist() == [0, 3]  # row 0 within 1.5 m -> STOP; row 1 -> ghost slot 2 (+1)
    a = Expert(stop_radius_m=0.5)(sim, torch.arange(2), goal, gr, alive)
    assert a.tolist() == [2, 3]
    none = torch.zeros(2, 3, dtype=torch.bool)
    assert Expert(stop_radius_m=0.1)(sim, torch.arange(2), goal, gr, none).tolist() == [0, 0]


def test_subgoal_tracker_advances_monotonically():
    sim = BoxSim(1)
    ref = torch.tensor([[[1.0, 0, -1], [2, 0, -1], [3, 0, -1], [4, 0, -1], [6, 0, -1], [8, 0, -1]]])
    tr = SubgoalTracker(1, 6)
    tr.reset(torch.arange(1), ref, torch.tensor([6]))
    sim.reset(["box_10_8"], torch.tensor([[1.0, 0, -1]]), torch.zeros(1))
    sg = tr.update(sim, torch.arange(1))
    assert sg.tolist() == [[4.0, 0, -1]] and tr.progress.tolist() == [3]  # last of the first run within 3 m
    sim.teleport(torch.arange(1), torch.tensor([[1.0, 0, -7.5]]), torch.zeros(1))  # far from everything
    assert tr.update(sim, torch.arange(1)).tolist() == [[4.0, 0, -1]]  # keeps the previous sub-goal
    sim.teleport(torch.arange(1), torch.tensor([[6.5, 0, -1]]), torch.zeros(1))
    assert tr.update(sim, torch.arange(1)).tolist() == [[8.0, 0, -1]] and tr.progress.tolist() == [5]


def test_collisions_count_every_collided_step_as_habitat():
    """Habitat's ``Collisions`` measure adds 1 per step with ``previous_step_collided``: blocked steps in a row
    count once each, also at the start position, and a step that slides to the wall counts too."""
    s = SimSettings(image_size=16)  # sliding on
    r = s.agent_radius_m
    sim = BoxSim(2, s)
    start = torch.tensor([[5.0, 0, -r], [5.0, 0, -r - 0.3]])  # at the z = 0 wall / 0.3 m before it
    sim.reset(["box_10_8"] * 2, start, torch.full((2,), math.pi))  # facing +z, the wall
    rec = PathRecorder(2)
    rec.reset(torch.arange(2), sim.positions)
    LowLevelController(sim, rec).single_step_control(torch.arange(2), start + torch.tensor([0.0, 0, 1.0]))
    # row 0: 4 blocked steps at the start; row 1: a free step, a step sliding 5 cm to the wall, 2 blocked steps
    assert rec.lengths.tolist() == [1, 3]
    assert rec.collisions.tolist() == [4, 3]
    m = episode_metrics(rec.path, rec.lengths, goal=start, collision_count=rec.collisions)
    assert m["collisions"].tolist() == [4.0, 3.0] and m["collision_rate"].tolist() == [4.0, 1.0]
    rec.reset(torch.tensor([0]), sim.positions[:1])
    assert rec.collisions.tolist() == [0, 3]  # reset zeroes the agents it starts again only
    # sliding off, no tryout: the agent stays put and each of the 4 blocked steps counts
    s2 = SimSettings(image_size=16, allow_sliding=False)
    sim2 = BoxSim(1, s2)
    sim2.reset(["box_10_8"], start[:1], torch.full((1,), math.pi))
    rec2 = PathRecorder(1)
    rec2.reset(torch.arange(1), sim2.positions)
    LowLevelController(sim2, rec2, tryout=False).single_step_control(torch.arange(1), start[:1] + torch.tensor([0.0, 0, 1.0]))
    assert rec2.collisions.tolist() == [4] and rec2.lengths.tolist() == [1]


def test_record_segments_equals_point_by_point_records():
    """Batched segment recording == one record() per point (zero-length segments, tiny steps, path overflow)."""
    g = torch.Generator().manual_seed(0)
    K, T = 6, 12
    recs = [PathRecorder(K, T), PathRecorder(K, T)]
    for r in recs:
        r.reset(torch.arange(K), torch.zeros(K, 3))
    for _ in range(5):
        idx = torch.tensor([0, 2, 3, 4, 5])
        a = recs[0].path[idx, recs[0].lengths[idx] - 1].clone()
        b = a + torch.randn(len(idx), 3, generator=g) * torch.tensor([1.0, 0.0, 1.0])
        b[1] = a[1]  # no move
        b[2] = a[2] + 0.0015  # points closer than 1 mm apart
        n = torch.ceil((b - a).norm(dim=-1) / 0.25).long().clamp(min=1)
        n[2] = 3
        recs[0].record_segments(idx, a, b, n)
        for s in range(1, int(n.max()) + 1):
            act = n >= s
            t = (s / n[act].float()).clamp(max=1.0)[:, None]
            recs[1].record(idx[act], a[act] + t * (b[act] - a[act]))
        for k in ("path", "lengths", "overflowed", "collided", "collisions"):
            assert torch.equal(getattr(recs[0], k), getattr(recs[1], k)), k
    assert int(recs[0].overflowed.sum()) > 0


if __name__ == "__main__":
    pytest.main([__file__])
