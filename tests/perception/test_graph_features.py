"""Blind graph features, the HDF5 view-feature loader (and its errors) and the feature-extraction command."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import torch

from etp_rl.data.mp3d_connectivity import load_scan_graph
from etp_rl.paths import data_root
from etp_rl.perception.graph_features import (
    BLIND_DIM,
    BLIND_FEATURE_NAMES,
    BlindGraphFeaturizer,
    FeatureFileError,
    GraphViewFeaturizer,
    HDF5ViewFeatures,
)
from etp_rl.sim.mp3d import MP3DGraphSim, yaw_to_target

ROOT = data_root()
pytestmark = pytest.mark.skipif(
    not (ROOT / "mp3d" / "connectivity" / "scans.txt").is_file(),
    reason=f"real MP3D graphs absent under {ROOT}; see docs/data.md §1",
)
SCAN = "17DRP5sb8fy"
VIEWS = ROOT / "mp3d" / "sample_views"
F = {n: i for i, n in enumerate(BLIND_FEATURE_NAMES)}


@pytest.fixture(scope="module")
def sim() -> MP3DGraphSim:
    return MP3DGraphSim(4, scans=[SCAN, "2azQ1b91cZZ"])


def test_blind_features_see_the_neighbours(sim):
    g = load_scan_graph(SCAN)
    a = 5
    sim.reset_nodes([SCAN] * 4, torch.full((4,), a), torch.tensor([0.0, 0.7, 2.0, 4.0]))
    x = BlindGraphFeaturizer()(sim, torch.arange(4))
    assert x.shape == (4, 12, BLIND_DIM) and torch.isfinite(x).all()
    nb = np.flatnonzero(g.adj[a])
    d = torch.as_tensor(g.floor_pos[nb] - g.floor_pos[a], dtype=torch.float32)
    for k in range(4):
        rel = torch.remainder(yaw_to_target(d) - sim.yaws[k], 2 * math.pi)
        views = torch.remainder(torch.round(rel / (math.pi / 6)).long(), 12)
        counts = torch.bincount(views, minlength=12).float()
        assert torch.equal(x[k, :, F["has_neighbour"]], (counts > 0).float())
        assert torch.allclose(x[k, :, F["num_neighbours/2"]] * 2, counts)
        assert x[k, :, F["node_degree/6"]].mul(6).eq(len(nb)).all()


def test_blind_features_turn_with_the_agent(sim):
    sim.reset_nodes([SCAN, SCAN, "2azQ1b91cZZ", "2azQ1b91cZZ"], torch.tensor([0, 9, 3, 40]), torch.full((4,), 0.3))
    f = BlindGraphFeaturizer()
    x = f(sim, torch.arange(4))
    sim.move_to(torch.arange(4), sim.nodes, sim.yaws + math.pi / 6)  # turn left by one view
    y = f(sim, torch.arange(4))
    assert torch.allclose(y[:, :-1], x[:, 1:], atol=1e-5)  # view k now shows what view k+1 showed


def test_blind_features_flag_stairs():
    scans = [s for s in ("2azQ1b91cZZ", "8194nk5LbLH", "zsNo4HB9uLZ", "X7HyMhZNoso")]
    for s in scans:
        g = load_scan_graph(s)
        dy = np.where(g.adj, g.floor_pos[None, :, 1] - g.floor_pos[:, None, 1], 0)
        i, j = np.unravel_index(np.argmax(dy), dy.shape)
        if dy[i, j] > 1.0:
            break
    else:
        pytest.skip("no staircase edge in these scans")
    sim = MP3DGraphSim(1, scans=[s])
    yaw = yaw_to_target(torch.as_tensor(g.floor_pos[j] - g.floor_pos[i], dtype=torch.float32))
    sim.reset_nodes([s], torch.tensor([int(i)]), yaw[None])
    x = BlindGraphFeaturizer()(sim, torch.tensor([0]))
    assert x[0, 0, F["max_abs_neighbour_dy/2"]] * 2 >= dy[i, j] - 1e-4  # climbing ahead


def _write(path, arrays: dict[str, np.ndarray]) -> None:
    with h5py.File(path, "w") as f:
        for k, v in arrays.items():
            f.create_dataset(k, data=v)


def test_hdf5_loader_picks_views_by_absolute_heading(sim, tmp_path):
    g = load_scan_graph(SCAN)
    vp = g.ids[0]
    # value = view index i, so the chosen MP3D view is readable from the features
    a = np.repeat(np.arange(36, dtype=np.float32)[:, None], 4, 1)
    _write(tmp_path / "f.h5", {f"{SCAN}_{vp}": a, f"{SCAN}_{g.ids[1]}": a})
    r = HDF5ViewFeatures(tmp_path / "f.h5", dim=4)
    sim.reset_nodes([SCAN] * 4, torch.zeros(4, dtype=torch.long), torch.tensor([0.0, math.pi / 6, 1.5 * math.pi, 0.1]))
    v = r.views([SCAN] * 4, [vp] * 4, sim.yaws)[..., 0]
    # yaw 0 = MP3D heading 0 -> middle-row image 12; view k is 30k° CCW = heading −30k° -> image 12 + (−k mod 12)
    assert v[0].tolist() == [12 + (-k) % 12 for k in range(12)]
    assert v[1, 0] == 12 + 11  # facing 30° left = heading 330°
    assert v[2, 0] == 12 + 3  # yaw 270° = heading 90° (turned right)
    assert torch.equal(v[3], v[0])  # 0.1 rad rounds to the same bin
    assert HDF5ViewFeatures(tmp_path / "f.h5", elevation="mean").views([SCAN], [vp], torch.zeros(1))[0, 0, 0] == 12
    feat = GraphViewFeaturizer(tmp_path / "f.h5")
    rgb, depth = feat(sim, torch.arange(4))
    assert rgb.shape == (4, 12, 4) and depth.shape == (4, 12, BLIND_DIM) and feat.rgb_dim == 4
    rgb0, _ = GraphViewFeaturizer(rgb_dim=8)(sim, torch.arange(4))
    assert rgb0.shape == (4, 12, 8) and rgb0.abs().sum() == 0


def test_hdf5_loader_errors(tmp_path):
    ok = {f"{SCAN}_abc": np.zeros((36, 8), np.float32)}
    _write(tmp_path / "ok.h5", ok)
    with pytest.raises(FeatureFileError, match="feature dimension 8, but 512 was expected"):
        HDF5ViewFeatures(tmp_path / "ok.h5", dim=512)
    with pytest.raises(KeyError, match="no features for scan '17DRP5sb8fy' viewpoint 'zzz'"):
        HDF5ViewFeatures(tmp_path / "ok.h5").views([SCAN], ["zzz"], torch.zeros(1))
    (tmp_path / "bad.h5").write_bytes((tmp_path / "ok.h5").read_bytes()[:300])
    with pytest.raises(FeatureFileError, match="corrupt"):
        HDF5ViewFeatures(tmp_path / "bad.h5")
    _write(tmp_path / "shape.h5", {f"{SCAN}_abc": np.zeros((20, 8), np.float32)})
    with pytest.raises(FeatureFileError, match=r"shape \(20, 8\); expected \[36, D\] or \[12, D\]"):
        HDF5ViewFeatures(tmp_path / "shape.h5")
    _write(tmp_path / "mixed.h5", {"a_b": np.zeros((36, 8)), "a_c": np.zeros((36, 9))})
    with pytest.raises(FeatureFileError, match="disagree"):
        HDF5ViewFeatures(tmp_path / "mixed.h5")
    with pytest.raises(FeatureFileError, match="does not exist"):
        HDF5ViewFeatures(tmp_path / "absent.h5")


@pytest.mark.skipif(not VIEWS.is_dir(), reason=f"sample views absent under {VIEWS}")
def test_extract_features_on_real_views(tmp_path):
    from etp_rl.perception.extract_features import extract

    assert extract(VIEWS, tmp_path / "a.h5", rgb_dim=64, input_size=112) == 1
    assert extract(VIEWS, tmp_path / "b.h5", rgb_dim=64, input_size=112) == 1
    key = f"{SCAN}_10c252c90fa24ef3b698c6f54d984c5c"
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        a, b = fa[key][()], fb[key][()]
    assert a.shape == (36, 64) and a.dtype == np.float32 and np.isfinite(a).all()
    assert np.array_equal(a, b)  # deterministic
    # real content: neighbouring headings (overlapping 30° apart) look more alike than opposite ones
    x = torch.nn.functional.normalize(torch.from_numpy(a[12:24]), dim=1)
    sim = x @ x.T
    near = torch.stack([sim[i, (i + 1) % 12] for i in range(12)]).mean()
    far = torch.stack([sim[i, (i + 6) % 12] for i in range(12)]).mean()
    assert near > far
    r = HDF5ViewFeatures(tmp_path / "a.h5", dim=64)
    assert r.views([SCAN], ["10c252c90fa24ef3b698c6f54d984c5c"], torch.zeros(1)).shape == (1, 12, 64)


if __name__ == "__main__":
    pytest.main([__file__])
