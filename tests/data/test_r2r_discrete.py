"""Discrete R2R JSON: exact round trip and errors naming file, path_id and field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from etp_rl.data import EpisodeFormatError, R2RPath, UnknownSplitError, load_r2r, load_r2r_split, save_r2r

PATHS = [
    R2RPath(5593, "vyrNrziPKCB", ("c8a5", "545d", "a93a"), 0.053, ("Exit the bedroom.", "Go left.", "Walk out."), 7.27),
    R2RPath(6539, "pa4otMbVnkk", ("6371",), 5.529, ("Walk down the hall.",), None, {"instr_encodings": [[1, 2]]}),
]


def test_round_trip(tmp_path: Path) -> None:
    p = save_r2r(tmp_path / "R2R_x.json", PATHS)
    assert load_r2r(p) == PATHS
    assert "distance" not in json.loads(p.read_text())[1]


@pytest.fixture
def raw(tmp_path: Path) -> list[dict]:
    return json.loads(save_r2r(tmp_path / "r.json", PATHS).read_text())


@pytest.mark.parametrize(
    "key,value,field,text",
    [
        ("scan", None, "scan", "missing"),
        ("path", [], "path", "non-empty"),
        ("path", ["a", 3], "path", "viewpoint"),
        ("heading", float("nan"), "heading", "finite"),
        ("heading", "0.1", "heading", "finite"),
        ("distance", -1.0, "distance", "non-negative"),
        ("instructions", "go", "instructions", "list of strings"),
        ("path_id", 5593, "path_id", "duplicate"),
    ],
)
def test_errors(tmp_path: Path, raw: list[dict], key, value, field, text) -> None:
    if value is None:
        del raw[1][key]
    else:
        raw[1][key] = value
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(raw))
    with pytest.raises(EpisodeFormatError, match=text) as ei:
        load_r2r(p)
    expected_id = 5593 if key == "path_id" else 6539
    assert (ei.value.file, ei.value.episode_id, ei.value.field) == (str(p), expected_id, field)


def test_truncated_and_unknown_split(tmp_path: Path) -> None:
    p = tmp_path / "t.json"
    p.write_text(save_r2r(tmp_path / "g.json", PATHS).read_text()[:-20])
    with pytest.raises(EpisodeFormatError, match="JSON"):
        load_r2r(p)
    with pytest.raises(UnknownSplitError, match="val_unseen"):
        load_r2r_split(tmp_path, "valid")


if __name__ == "__main__":
    pytest.main([__file__])
