"""R2R / R2R-CE episodes on the MP3D graphs: counts, conventions, mapping statistics, tokenisation, bad input."""

from __future__ import annotations

import gzip
import json
import math

import numpy as np
import pytest

from etp_rl.data.errors import EpisodeFormatError
from etp_rl.data.mp3d_connectivity import load_scan_graph
from etp_rl.data.r2r_graph import (
    bert_tokenizer,
    r2r_ce_graph_episodes,
    r2r_graph_episodes,
    tokenize,
    yaw_from_quaternion,
)
from etp_rl.data.vlnce_files import load_split
from etp_rl.paths import data_root

ROOT = data_root()
pytestmark = pytest.mark.skipif(
    not (ROOT / "r2r" / "R2R_val_unseen.json").is_file(),
    reason=f"real R2R data absent under {ROOT}; see docs/data.md §1 and run "
    "`python -m etp_rl.data.verify`",
)


@pytest.fixture(scope="module")
def val_unseen():
    return r2r_graph_episodes("val_unseen")


@pytest.fixture(scope="module")
def val_unseen_ce():
    return r2r_ce_graph_episodes("val_unseen")


def test_discrete_counts_and_ids(val_unseen):
    eps, rep = val_unseen
    # docs/data.md: val_unseen 783 paths, 2349 instructions, 11 scans
    assert len(eps) == 2349 and rep.n_skipped == 0
    assert len({e.trajectory_id for e in eps}) == 783 and len({e.scan for e in eps}) == 11
    assert len({e.episode_id for e in eps}) == len(eps)
    e = eps[0]
    assert e.episode_id == e.trajectory_id * 10
    assert 4 <= len(e.path) <= 7


def test_start_yaw_is_two_pi_minus_heading(val_unseen):
    raw = json.loads((ROOT / "r2r" / "R2R_val_unseen.json").read_text())
    e = val_unseen[0][0]
    assert e.start_yaw == pytest.approx((2 * math.pi - raw[0]["heading"]) % (2 * math.pi))


def test_tokeniser_is_bert_base_uncased():
    tok = bert_tokenizer()
    assert tok.vocab_size == 30522
    assert tokenize(["Walk to the other end."])[0] == (101, 3328, 2000, 1996, 2060, 2203, 1012, 102)
    long = tokenize(["left " * 200], max_len=80)[0]
    assert len(long) == 80 and long[0] == 101 and long[-1] == 102


def test_ce_mapping_matches_r2r_paths(val_unseen_ce):
    eps, rep = val_unseen_ce
    # docs/data.md: 1839 val_unseen episodes, 613 trajectories
    assert len(eps) == 1839 and rep.n_skipped == 0
    assert len({e.trajectory_id for e in eps}) == 613
    s = rep.summary()
    assert s["start_match"] > 0.98 and s["path_match"] > 0.97  # navmesh-snapped starts sometimes move (docs/data.md §4)
    assert s["point_err"]["p50"] < 0.01 and s["point_err"]["max"] < 2.0
    assert 0.0 < s["point_dy"]["p50"] < 0.3  # R2R-CE y sits ~0.1 m above camera z - height (docs/data.md §4)
    for e in eps[:20]:
        assert e.ce_geodesic is not None and e.ce_geodesic > 0


def test_ce_yaw_from_quaternion():
    # start_rotation [0, sin(phi/2), 0, cos(phi/2)]
    phi = 1.3
    assert yaw_from_quaternion([0.0, math.sin(phi / 2), 0.0, math.cos(phi / 2)]) == pytest.approx(phi)
    eps, _ = r2r_ce_graph_episodes("val_seen")
    raw = json.loads((ROOT / "r2r" / "R2R_val_seen.json").read_text())
    heading = {p["path_id"]: p["heading"] for p in raw}
    diff = [abs(math.remainder(e.start_yaw - (2 * math.pi - heading[e.trajectory_id]), 2 * math.pi)) for e in eps]
    assert max(diff) <= math.radians(15) + 1e-6  # docs/data.md §4: within ±15° of 2π − heading (quantised)


def test_graph_geodesic_vs_ce_geodesic(val_unseen_ce):
    eps, _ = val_unseen_ce
    d = []
    for e in eps:
        g = load_scan_graph(e.scan)
        d.append(g.dist[g.node(e.start), g.node(e.goal)] - e.ce_geodesic)
    d = np.asarray(d)
    # graph paths join camera centres with straight edges; the navmesh path is a different curve: close, not equal
    assert np.all(np.isfinite(d))
    assert abs(np.median(d)) < 1.0 and np.percentile(np.abs(d), 90) < 3.0


def test_bad_input_names_what_and_where(tmp_path, val_unseen):
    (tmp_path / "r2r").mkdir()
    raw = json.loads((ROOT / "r2r" / "R2R_val_unseen.json").read_text())[:3]
    raw[1]["path"][2] = "0" * 32
    raw[2]["scan"] = "NOPE"
    (tmp_path / "r2r" / "R2R_val_unseen.json").write_text(json.dumps(raw))
    conn = tmp_path / "mp3d" / "connectivity"
    conn.mkdir(parents=True)
    for s in {r["scan"] for r in raw[:2]}:
        (conn / f"{s}_connectivity.json").write_bytes((ROOT / "mp3d/connectivity" / f"{s}_connectivity.json").read_bytes())
    with pytest.raises(EpisodeFormatError, match=r"path\[2\].*not an included viewpoint") as ei:
        r2r_graph_episodes("val_unseen", tmp_path)
    assert ei.value.episode_id == raw[1]["path_id"] and "R2R_val_unseen.json" in str(ei.value)
    eps, rep = r2r_graph_episodes("val_unseen", tmp_path, on_error="skip")
    assert len(eps) == 3 and rep.n_skipped == 6 and rep.n_read == 9  # counted and reported, never silent
    assert any("scan" in k and "NOPE" in k for k in rep.skipped)
    with pytest.raises(EpisodeFormatError, match="not in the graph set"):
        r2r_graph_episodes("val_unseen", graphs={}, on_error="raise")
    with pytest.raises(ValueError, match="no ground truth"):
        r2r_graph_episodes("test")
    (tmp_path / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen").mkdir(parents=True)
    (tmp_path / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen/val_unseen.json.gz").write_bytes(b"\x1f\x8bnot gzip")
    with pytest.raises(EpisodeFormatError, match="not a valid gzip file") as ei:
        r2r_ce_graph_episodes("val_unseen", tmp_path)
    assert "val_unseen.json.gz" in str(ei.value)


def test_ce_far_point_is_reported(tmp_path):
    src = ROOT / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen/val_unseen.json.gz"
    with gzip.open(src, "rt") as fh:
        data = json.load(fh)
    data["episodes"] = data["episodes"][:5]
    data["episodes"][3]["reference_path"][1][0] += 9.0
    d = tmp_path / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen"
    d.mkdir(parents=True)
    with gzip.open(d / "val_unseen.json.gz", "wt") as fh:
        json.dump(data, fh)
    (tmp_path / "r2r").mkdir()
    (tmp_path / "r2r" / "R2R_val_unseen.json").write_bytes((ROOT / "r2r" / "R2R_val_unseen.json").read_bytes())
    (tmp_path / "mp3d").symlink_to(ROOT / "mp3d")
    with pytest.raises(EpisodeFormatError, match=r"reference_path\[1\]"):
        r2r_ce_graph_episodes("val_unseen", tmp_path)
    eps, rep = r2r_ce_graph_episodes("val_unseen", tmp_path, on_error="skip")
    assert len(eps) == 4 and rep.n_skipped == 1


def _ce_root(tmp_path, edit) -> tuple:
    """A data root with the first 5 val_unseen R2R-CE episodes, ``edit(data)`` applied, and the real R2R / MP3D."""
    src = ROOT / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen/val_unseen.json.gz"
    with gzip.open(src, "rt") as fh:
        data = json.load(fh)
    data["episodes"] = data["episodes"][:5]
    edit(data)
    d = tmp_path / "r2r_ce/R2R_VLNCE_v1-3_preprocessed/val_unseen"
    d.mkdir(parents=True)
    with gzip.open(d / "val_unseen.json.gz", "wt") as fh:
        json.dump(data, fh)  # writes NaN as the literal NaN, which JSON readers accept
    (tmp_path / "r2r").symlink_to(ROOT / "r2r")
    (tmp_path / "mp3d").symlink_to(ROOT / "mp3d")
    return data, d / "val_unseen.json.gz"


def _set_ep(i, key, value, sub=None):
    def edit(data):
        ep = data["episodes"][i]
        if value is _DEL:
            del ep[key]
        elif sub is None:
            ep[key] = value
        else:
            ep[key][sub[0]][sub[1]] = value
    return edit


_DEL = object()
# (what, edit, index of the episode named (None: file level), field, text in the reason)
CE_BAD = [
    ("NaN reference point", _set_ep(3, "reference_path", math.nan, (1, 0)), 3, "reference_path[1][0]", "finite"),
    ("zero quaternion", _set_ep(2, "start_rotation", [0.0, 0.0, 0.0, 0.0]), 2, "start_rotation", "unit quaternion"),
    ("string rotation", _set_ep(1, "start_rotation", "0 0 0 1"), 1, "start_rotation", "expected a list"),
    ("string in rotation", _set_ep(1, "start_rotation", [0.0, "0.7", 0.0, 0.7]), 1, "start_rotation[1]",
     "expected a number"),
    ("empty episodes", lambda d: d.__setitem__("episodes", []), None, "episodes", "empty list"),
    ("missing goals", _set_ep(4, "goals", _DEL), 4, "goals", "missing"),
    ("empty goals", _set_ep(4, "goals", []), 4, "goals", "empty"),
    ("empty instruction", _set_ep(0, "instruction", {"instruction_text": ""}), 0, "instruction.instruction_text",
     "empty"),
]


@pytest.mark.parametrize("what,edit,i,fld,text", CE_BAD, ids=[c[0] for c in CE_BAD])
def test_ce_reader_is_the_validated_reader(tmp_path, what, edit, i, fld, text):
    """The graph world raises the house world's error (same file, episode, field) for every malformed episode."""
    data, f = _ce_root(tmp_path, edit)
    eid = None if i is None else data["episodes"][i]["episode_id"]
    for on_error in ("raise", "skip"):  # a malformed file is never skipped over
        with pytest.raises(EpisodeFormatError, match=text) as ei:
            r2r_ce_graph_episodes("val_unseen", tmp_path, on_error=on_error)
        assert (ei.value.file, ei.value.episode_id, ei.value.field) == (str(f), eid, fld)
    with pytest.raises(EpisodeFormatError) as house:
        load_split(tmp_path / "r2r_ce", "val_unseen")
    assert str(house.value) == str(ei.value)


def test_ce_reader_result_unchanged_on_good_input(tmp_path):
    _, _ = _ce_root(tmp_path, lambda d: None)
    eps, rep = r2r_ce_graph_episodes("val_unseen", tmp_path)
    ef = load_split(tmp_path / "r2r_ce", "val_unseen")
    assert len(eps) == 5 and rep.n_skipped == 0
    for g, e in zip(eps, ef.episodes):
        assert (g.episode_id, g.trajectory_id, g.scan) == (e.episode_id, e.trajectory_id, e.scan)
        assert g.instruction_text == e.instruction.instruction_text
        assert g.start_yaw == yaw_from_quaternion(e.start_rotation)
        assert g.ce_geodesic == e.info["geodesic_distance"]


if __name__ == "__main__":
    pytest.main([__file__])
