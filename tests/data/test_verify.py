"""The data-verify command: intact root passes; missing and altered files are named with their source."""

from __future__ import annotations

import shutil

import pytest

from etp_rl.data.verify import format_report, load_manifest, main, verify
from etp_rl.paths import data_root

ROOT = data_root()


def test_manifest_is_consistent():
    m = load_manifest()
    assert len(m.files) == 140 and len({f["path"] for f in m.files}) == 140
    assert set(m.groups) == {"r2r", "r2r_ce", "connectivity", "scenes", "sample_views"}
    for g in m.groups.values():
        assert g["official"] and g["copied_from"] and g["license"]


def test_missing_root_lists_everything_with_sources(tmp_path, capsys):
    rc = main(["--root", str(tmp_path / "absent"), "--quick"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "0 ok, 140 missing" in out and "MISSING  r2r/R2R_train.json" in out
    assert "official source: jacobkrantz/VLN-CE" in out and "does not exist" in out


@pytest.mark.skipif(not (ROOT / "SHA256SUMS").is_file(), reason=f"real data absent under {ROOT}")
def test_real_root_passes_and_alterations_are_caught(tmp_path):
    rep = verify(ROOT, groups=["r2r", "scenes"])
    assert rep.passed and len(rep.ok) == 7
    # a copy with one file changed in content (same size), one truncated and one deleted
    for sub in ("r2r", "mp3d"):
        (tmp_path / sub).mkdir()
    for f in ("R2R_val_seen.json", "R2R_val_unseen.json", "R2R_test.json"):
        shutil.copy(ROOT / "r2r" / f, tmp_path / "r2r" / f)
    for s in ("train", "val", "test"):
        shutil.copy(ROOT / "mp3d" / f"scenes_{s}.txt", tmp_path / "mp3d" / f"scenes_{s}.txt")
    b = bytearray((tmp_path / "r2r/R2R_val_seen.json").read_bytes())
    b[100] ^= 1
    (tmp_path / "r2r/R2R_val_seen.json").write_bytes(bytes(b))
    (tmp_path / "mp3d/scenes_val.txt").write_text("2azQ1b91cZZ\n")
    rep = verify(tmp_path, groups=["r2r", "scenes"])
    assert rep.missing == ["r2r/R2R_train.json"]
    why = dict(rep.altered)
    assert "sha256" in why["r2r/R2R_val_seen.json"] and "size" in why["mp3d/scenes_val.txt"]
    text = format_report(rep)
    assert "ALTERED  r2r/R2R_val_seen.json" in text and "niessner/Matterport" in text
    with pytest.raises(ValueError, match="unknown group"):
        verify(tmp_path, groups=["nope"])


if __name__ == "__main__":
    pytest.main([__file__])
