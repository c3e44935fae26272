"""House-world episodes: drafts, reference paths, GT follower, grounded instructions, deterministic files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from etp_rl.data.speakers import ConciseSpeaker
from etp_rl.data.speakers.concise import OBJECT_WORDS
from etp_rl.data.vlnce_files import load_split
from etp_rl.paths import envs_root
from etp_rl.sim.base import STOP
from etp_rl.sim.house import HouseSim
from etp_rl.sim.house.episode_sampler import draw_r2r, draw_rxr, follow_paths, make_episodes
from etp_rl.sim.house.world_generator import generate_world, tokenize


@pytest.fixture(scope="module")
def sim():
    torch.set_num_threads(1)
    return HouseSim("house_default", batch_size=1)


def test_r2r_drafts_and_follower(sim):
    sid = sim.world.scene_ids("train")[1]
    rng = np.random.default_rng(0)
    drafts = [draw_r2r(sim, sid, rng) for _ in range(6)]
    geo = sim.assets(sid).geodesic(0.1)
    for d in drafts:
        assert d is not None and 5.0 <= d.geodesic_m <= 20.0
        assert np.allclose(d.reference[0], d.start) and np.allclose(d.reference[-1], d.goal)
        assert all(geo.is_free_segment(a, b) for a, b in zip(d.reference[:-1], d.reference[1:]))
    for d, g in zip(drafts, follow_paths(sim, sid, drafts)):
        assert g is not None and g.actions[-1] == STOP and len(g.locations) == g.forward_steps + 1
        assert math.hypot(g.locations[-1][0] - d.goal[0], g.locations[-1][2] - d.goal[1]) < 0.2 + 1e-6
        assert g.forward_steps * 0.25 >= d.geodesic_m - 0.3


def test_rxr_is_longer_than_shortest(sim):
    sid = sim.world.scene_ids("train")[2]
    d = draw_rxr(sim, sid, np.random.default_rng(1))
    assert d is not None
    length = float(np.hypot(*np.diff(d.path, axis=0).T).sum())
    assert length >= 1.2 * d.geodesic_m and 8.0 <= length <= 30.0


def test_instructions_name_only_visible_things(sim):
    sid = sim.world.scene_ids("val_unseen")[0]
    a = sim.assets(sid)
    rng = np.random.default_rng(2)
    drafts = [draw_r2r(sim, sid, rng) for _ in range(5)]
    eps, gt, descs = make_episodes(sim, drafts, follow_paths(sim, sid, drafts), ConciseSpeaker(0), rng, 1)
    assert len(eps) == 5 and set(gt) == {str(e.episode_id) for e in eps}
    words = {w: c for c, ws in OBJECT_WORDS.items() for w in ws if " " not in w}
    for e, d in zip(eps, descs):
        text = e.instruction.instruction_text.lower()
        named = {l.category for s in d.segments for l in s.landmarks} | ({d.stop_landmark.category}
                                                                      if d.stop_landmark else set())
        for w in tokenize(text):
            if w in words and w not in ("closet",):  # "closet" is also a room
                assert any(words[w] == c or w in OBJECT_WORDS.get(c, ()) for c in named), (w, text, named)
        assert d.rooms[0].split()[0] in text or len(d.rooms) == 1
        assert d.goal_room == a.house.rooms[int(a.house.room_at(*d.positions[-1][::2]))].type
        assert len(d.rel_next) == len(d.viewpoints) - 1
        assert 10 <= len(tokenize(text)) <= 60


def _tiny_world(tmp: Path) -> Path:
    m = json.loads((envs_root() / "house_default" / "manifest.json").read_text())
    m["name"] = "tiny"
    m["splits"] = {"train": {"houses": 2}, "val_unseen": {"houses": 1}}
    m["episodes"]["r2r"].update(train=3, val_seen=1, val_unseen=2)
    m["episodes"]["rxr"].update(train=1, val_seen=1, val_unseen=1)
    (tmp / "tiny").mkdir()
    (tmp / "tiny" / "manifest.json").write_text(json.dumps(m))
    return tmp / "tiny"


def test_generation_is_deterministic_and_loadable(tmp_path):
    world = _tiny_world(tmp_path)
    s1 = generate_world(str(world), tmp_path / "a", previews=False)
    s2 = generate_world(str(world), tmp_path / "b", previews=False)
    assert s1 == s2
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.gz"))
    assert len(files) == 12
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    ef = load_split(tmp_path / "a" / "r2r", "val_unseen")
    assert len(ef.episodes) == 2 and set(ef.gt) == {str(e.episode_id) for e in ef.episodes}
    assert all(e.scene_id == "tiny/h0002" for e in ef.episodes)
    rx = load_split(tmp_path / "a" / "rxr", "train", role="guide")
    assert rx.episodes[0].task_id == 2 and isinstance(rx.episodes[0].episode_id, str)


def test_default_world_files(sim):
    root = envs_root() / "house_default"
    if not (root / "r2r" / "val_unseen" / "val_unseen.json.gz").exists():
        pytest.skip("house_default episodes not generated: python -m etp_rl.sim.house.world_generator --world house_default")
    unseen = set(sim.world.scene_ids("val_unseen"))
    ef = load_split(root / "r2r", "val_unseen")
    assert len(ef.episodes) > 100 and all(e.scene_id in unseen for e in ef.episodes)
    stats = json.loads((root / "stats.json").read_text())["r2r/val_unseen"]  # long paths: a hard world
    g = np.array([e.info["geodesic_distance"] for e in ef.episodes])
    assert abs(g.mean() - stats["geodesic_mean_m"]) < 0.01 and g.mean() >= 10.0 and np.percentile(g, 5) >= 6.0
    tr = load_split(root / "r2r", "train")
    assert not {e.scene_id for e in tr.episodes} & unseen
    for e in ef.episodes[:: max(1, len(ef.episodes) // 8)]:  # goals reachable from the start
        sim.reset([e.scene_id], torch.tensor([e.start_position]), torch.zeros(1))
        d = sim.geodesic_distance(torch.arange(1), torch.tensor([[e.start_position]]), torch.tensor([e.goals[0].position]))
        assert torch.isfinite(d).all() and abs(d.item() - e.info["geodesic_distance"]) < 0.05


if __name__ == "__main__":
    pytest.main([__file__])
