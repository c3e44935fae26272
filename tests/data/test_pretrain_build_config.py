"""``python -m etp_rl.data.pretrain.build``: a sharded pretraining set from a typed YAML config + overrides."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

from etp_rl.data.episode import Goal, Instruction, VLNEpisode
from etp_rl.data.pretrain import PretrainSet
from etp_rl.data.pretrain.build import build_from_config, load_set_config, main
from etp_rl.data.vlnce_files import save_episodes


def _file(tmp_path, name, n):
    eps = [VLNEpisode(episode_id=i, trajectory_id=i, scene_id=f"house_{i % 2}", start_position=(0.0, 0.0, 0.0),
                      start_rotation=(0.0, 0.0, 0.0, 1.0), instruction=Instruction(f"{name} walk to the door {i}"),
                      goals=(Goal((1.0, 0.0, 1.0)),), reference_path=((0.0, 0.0, 0.0), (1.0, 0.0, 1.0)))
           for i in range(n)]
    return save_episodes(tmp_path / f"{name}.json.gz", eps)


@pytest.fixture
def yaml_cfg(tmp_path):
    a, b = _file(tmp_path, "r2r", 7), _file(tmp_path, "gem", 3)
    y = tmp_path / "mix.yaml"
    y.write_text(f"total: 20\nshard_size: 8\nsources:\n  - {{name: r2r, path: {a}, task_id: 1, ratio: 3}}\n"
                 f"  - {{name: gemini, path: {b}, task_id: 3, ratio: 1}}\n")
    return y


def test_yaml_and_overrides_drive_the_mixture(yaml_cfg, tmp_path):
    cfg = load_set_config(yaml_cfg, ["total=12", "sources.1.ratio=3"])
    assert cfg.total == 12 and cfg.sources[1].ratio == 3.0 and cfg.sources[0].max_cycles == 100
    fake_tok = lambda texts: [(101, *[len(w) for w in t.split()], 102) for t in texts]  # noqa: E731
    man = build_from_config(cfg, tmp_path / "set", tokenize=fake_tok)
    assert [(s["name"], s["task_id"], s["count"]) for s in man["sources"]] == [("r2r", 1, 6), ("gemini", 3, 6)]
    ds = PretrainSet(tmp_path / "set")
    assert len(ds) == 12 and np.bincount(ds.task_ids(), minlength=4).tolist() == [0, 6, 0, 6]
    assert {ds[i].source for i in range(12)} == {"r2r", "gemini"}


def test_bad_config_is_an_error_naming_the_key(yaml_cfg):
    with pytest.raises((ConfigAttributeError, ConfigKeyError), match="shards"):
        load_set_config(yaml_cfg, ["shards=3"])
    with pytest.raises(ValidationError, match="total"):
        load_set_config(yaml_cfg, ["total=many"])


def test_cli_with_the_real_tokenizer(yaml_cfg, tmp_path):
    man = main(["--out", str(tmp_path / "cli"), "--config", str(yaml_cfg)])
    assert man["n"] == 20 and [s["count"] for s in man["sources"]] == [15, 5]
    rec = PretrainSet(tmp_path / "cli")[0]
    assert rec.tokens[0] == 101 and rec.tokens[-1] == 102  # bert-base-uncased [CLS] ... [SEP]


if __name__ == "__main__":
    pytest.main([__file__])
