"""Procedural houses: deterministic, 4-10 typed rooms, doors, furniture inside rooms, every room reachable."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from etp_rl.sim.house import generate_house, load_world
from etp_rl.sim.house.catalog import FURNITURE, ROOM_TYPES
from etp_rl.sim.house.occupancy import occupancy_grid
from etp_rl.sim.house.topdown import save_panorama_strip, save_topdown


def test_deterministic_per_seed():
    a, b, c = generate_house("x", 5), generate_house("x", 5), generate_house("x", 6)
    assert np.array_equal(a.boxes, b.boxes) and [o.category for o in a.objects] == [o.category for o in b.objects]
    assert not (a.boxes.shape == c.boxes.shape and np.array_equal(a.boxes, c.boxes))


@pytest.mark.parametrize("seed", range(8))
def test_rooms_doors_furniture_reachable(seed):
    h = generate_house("x", 1000 + seed)
    assert 4 <= len(h.rooms) <= 10
    types = [r.type for r in h.rooms]
    assert {"living room", "hallway"} <= set(types) and all(t in ROOM_TYPES for t in types)
    assert len(h.doors) >= len(h.rooms) - 1
    for o in h.objects:
        x0, z0, x1, z1 = h.rooms[o.room].rect
        assert x0 <= o.box[0] < o.box[3] <= x1 and z0 <= o.box[2] < o.box[5] <= z1
        assert o.category in {s.category for s in FURNITURE[h.rooms[o.room].type]}
    solid = [o for o in h.objects if o.obstacle]
    for i, a in enumerate(solid):  # no two obstacles overlap
        for b in solid[i + 1:]:
            assert not (a.box[0] < b.box[3] - 1e-6 and b.box[0] < a.box[3] - 1e-6 and
                        a.box[2] < b.box[5] - 1e-6 and b.box[2] < a.box[5] - 1e-6)
    grid = occupancy_grid(h, 0.1)
    free = grid.free(0.18)  # reachable even for the RxR-CE agent
    lab, _ = ndimage.label(free)
    comps = {int(np.bincount(lab[(grid.room == r.index) & free]).argmax()) if ((grid.room == r.index) & free).any()
             else -1 for r in h.rooms}
    assert len(comps) == 1 and -1 not in comps


def test_world_splits_and_errors():
    w = load_world("house_default")
    tr, vs, vu = w.scene_ids("train"), w.scene_ids("val_seen"), w.scene_ids("val_unseen")
    assert tr == vs and not set(tr) & set(vu) and tr[0] == "house_default/h0000"
    assert len(tr) == w.manifest["splits"]["train"]["houses"]
    assert w.house(tr[3]) is w.house("h0003")
    g = w.manifest["generator"]
    for name in ("h0000", "h0003", w.scene_ids("val_unseen")[0]):  # the default world: big houses
        h = w.house(name)
        assert g["min_rooms"] <= len(h.rooms) <= g["max_rooms"] and g["min_rooms"] >= 8
        assert h.size[0] >= 12.0 and sum(r.type == "bedroom" for r in h.rooms) >= 1
    with pytest.raises(ValueError, match="no split"):
        w.scene_ids("test")
    with pytest.raises(ValueError, match="unknown house world"):
        load_world("nope")
    with pytest.raises(ValueError, match="rooms per house"):
        generate_house("x", 1, min_rooms=2)
    with pytest.raises(ValueError, match="rooms per house"):
        generate_house("x", 1, max_rooms=14)
    with pytest.raises(ValueError, match="room_len_m"):
        generate_house("x", 1, room_len_m=(2.0, 3.0))


@pytest.mark.parametrize("n", [12, 13])
def test_big_houses_have_typed_look_alike_rooms(n):
    h = generate_house("x", 77 + n, n, n, (3.0, 3.8))
    types = [r.type for r in h.rooms]
    assert len(types) == n and all(types) and types.count("bedroom") + types.count("bathroom") >= 3
    assert h.size[0] >= 15.0


def test_pictures(tmp_path):
    h = generate_house("x", 1003)
    p = save_topdown(tmp_path / "map.png", h, np.array([[1.0, 0, 1.0], [3.0, 0, 2.0]]), np.array([[1.0, 0, 1.0]]))
    q = save_panorama_strip(tmp_path / "pano.png", np.zeros((12, 3, 8, 8), np.uint8), np.ones((12, 1, 8, 8)))
    assert p.stat().st_size > 10_000 and q.stat().st_size > 0


def test_docstring_examples_run():
    import doctest

    import etp_rl.data.speakers.concise as concise
    import etp_rl.sim.house.house_sim as house_sim

    for mod in (house_sim, concise):
        res = doctest.testmod(mod)
        assert res.attempted > 0 and res.failed == 0, mod.__name__


if __name__ == "__main__":
    pytest.main([__file__])
