"""The r2r furniture catalog is opt-in: the default catalog draws exactly what it drew before, the r2r one adds
its R2R objects, a world manifest picks it, and the house_r2rlang world's committed episodes were checked."""

import json

import pytest

from etp_rl.paths import envs_root
from etp_rl.sim.house import generate_house
from etp_rl.sim.house.catalog import FURNITURE, FURNITURE_R2R
from etp_rl.sim.house.world import load_world


def _objects(h):
    return [(o.category, o.colour, o.room, o.box) for o in h.objects]


def test_default_catalog_is_the_default():
    for seed in (3, 11):
        a, b = generate_house("x", seed), generate_house("x", seed, catalog="default")
        assert _objects(a) == _objects(b) and a.boxes.tobytes() == b.boxes.tobytes()


def test_r2r_catalog_extends_the_default():
    for room, specs in FURNITURE.items():
        assert FURNITURE_R2R[room][:len(specs)] == specs
    cats = {o.category for s in range(6) for o in generate_house("x", 100 + s, 8, 13, (3.0, 3.8), "r2r").objects}
    assert {"lamp", "kitchen island", "stool", "bench", "dresser"} <= cats
    stools = [o for s in range(6) for o in generate_house("x", 100 + s, 8, 13, (3.0, 3.8), "r2r").objects
              if o.category == "stool"]
    assert stools  # stools stand round a kitchen island


def test_unknown_catalog_names_the_choices():
    with pytest.raises(ValueError, match="catalogs: \\['default', 'r2r'\\]"):
        generate_house("x", 1, catalog="fancy")


def test_manifest_selects_the_catalog():
    w = load_world("house_r2rlang")
    assert w.manifest["generator"]["catalog"] == "r2r"
    assert "catalog" not in load_world("house_default").manifest["generator"]


def test_r2rlang_world_files_are_faithful():
    root = envs_root() / "house_r2rlang"
    if not (root / "stats.json").exists():
        pytest.skip("house_r2rlang not generated: python -m etp_rl.sim.house.world_generator --world house_r2rlang")
    stats = json.loads((root / "stats.json").read_text())
    for split in ("train", "val_seen", "val_unseen"):
        s = stats[f"r2r/{split}"]
        assert s["faithfulness_violations"] == 0 and s["episodes"] > 0
        assert 20 <= s["words_mean"] <= 35


def test_tiny_r2rlang_world_generates_checked_clause_instructions(tmp_path):
    from etp_rl.data.vlnce_files import load_split
    from etp_rl.sim.house.world_generator import generate_world

    m = json.loads((envs_root() / "house_r2rlang" / "manifest.json").read_text())
    m["name"] = "tiny_r2rlang"
    m["splits"] = {"train": {"houses": 1}, "val_unseen": {"houses": 1}}
    m["episodes"]["r2r"].update(train=4, val_seen=1, val_unseen=2)
    (tmp_path / "tiny_r2rlang").mkdir()
    (tmp_path / "tiny_r2rlang" / "manifest.json").write_text(json.dumps(m))
    stats = generate_world(str(tmp_path / "tiny_r2rlang"), tmp_path / "out", previews=False)
    assert set(stats) == {"r2r/train", "r2r/val_seen", "r2r/val_unseen"}  # no rxr style in this manifest
    assert all(s["faithfulness_violations"] == 0 for s in stats.values())
    eps = load_split(tmp_path / "out" / "r2r", "train").episodes
    assert len(eps) == 4 and all(15 <= len(e.instruction.instruction_text.split()) <= 45 for e in eps)


def test_manifest_speaker_options_reach_the_speaker():
    from etp_rl.sim.house.world_generator import _speaker

    m = json.loads((envs_root() / "house_r2rlang" / "manifest.json").read_text())
    opts = m["episodes"]["r2r"]["speaker_options"]
    assert opts == {"dangling_pronouns": True}  # the world's episodes were spoken with them
    few, all_ = _speaker("r2r_clauses", 0), _speaker("r2r_clauses", 0, opts)
    assert sum(map(len, few.by_type.values())) + 90 == sum(map(len, all_.by_type.values()))
    with pytest.raises(ValueError, match="speaker_options"):
        _speaker("concise", 0, opts)
