"""The annotation stage on the real house world: truth from the house, rendering, episodes file (small, fast)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("etp_rl.sim.house", reason="HouseSim (sim/house) is not available")

from etp_rl.data.annotate import AnnotateConfig, LocalAnnotator, make_client, trajectory_headings  # noqa: E402
from etp_rl.data.annotate.stats import words  # noqa: E402
from etp_rl.data.episode import Goal, Instruction, VLNEpisode  # noqa: E402
from etp_rl.data.vlnce_files import load_episodes  # noqa: E402
from etp_rl.sim.house import HouseSim  # noqa: E402
from etp_rl.stages.annotate import annotate_house, house_render_fn, house_truth  # noqa: E402


@pytest.fixture(scope="module")
def sim_and_paths():
    sim = HouseSim("house_default")
    sid = sim.world.scene_ids("train")[0]
    paths = []
    for k in range(12):
        pts = sim.sample_navigable_points(sid, 2, seed=10 + k)
        sim.reset([sid], pts[:1], torch.zeros(1))
        path = sim.shortest_path(0, pts[0], pts[1]).numpy()
        d = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        vp = np.concatenate([path[np.unique(np.searchsorted(d, np.arange(0, d[-1], 2.0)))], path[-1:]])
        if len(vp) >= 3 and trajectory_headings(vp, 0.0).keep:
            paths.append(vp)
        if len(paths) == 2:
            break
    return sim, sid, paths


def test_house_truth_and_render(sim_and_paths):
    sim, sid, paths = sim_and_paths
    p = paths[0]
    h = trajectory_headings(p, 0.0)
    truth = house_truth(sim, sid, p, h.yaws)
    house = sim.assets(sid).house
    assert len(truth) == len(p)
    names = {o.category.replace("_", " ") for o in house.objects}
    rooms = {r.type for r in house.rooms}
    for t in truth:
        assert t.room in rooms and all(l.name in names for l in t.landmarks)
    assert sum(len(t.landmarks) for t in truth) > 0
    rgb = house_render_fn(sim, 16)(sid, p.astype(np.float32), h.yaws.astype(np.float32))
    assert rgb.shape == (len(p), 12, 3, 16, 16) and rgb.dtype == np.uint8


def test_annotate_house_writes_task3_episodes(sim_and_paths, tmp_path):
    sim, sid, paths = sim_and_paths
    eps = [VLNEpisode(episode_id=i, trajectory_id=i, scene_id=sid, start_position=tuple(map(float, p[0])),
                      start_rotation=(0.0, 0.0, 0.0, 1.0), instruction=Instruction("walk to the goal"),
                      goals=(Goal(tuple(map(float, p[-1]))),), reference_path=tuple(tuple(map(float, q)) for q in p))
           for i, p in enumerate(paths)]
    stats = annotate_house(eps, sim, make_client("local"), tmp_path, cfg=AnnotateConfig(png_dir=str(tmp_path / "png")),
                           image_size=16)
    assert stats["annotated"] == len(paths) and stats["instructions_per_trajectory"] == 6
    out = load_episodes(tmp_path / "episodes.json.gz").episodes
    assert len(out) == 6 * len(paths) and {e.task_id for e in out} == {3}
    house_words = {w for o in sim.assets(sid).house.objects for w in words(o.category.replace("_", " "))}
    for e in out:
        assert len(words(e.instruction.instruction_text)) >= 5
    assert (tmp_path / "stats.md").read_text().count("|") > 10
    assert len(list((tmp_path / "png").glob("*.png"))) == sum(len(p) for p in paths)
    assert house_words  # the house has named objects for the annotator to use


if __name__ == "__main__":
    pytest.main([__file__])
