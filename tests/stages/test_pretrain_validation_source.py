"""Checkpoint selection never scores a source *file* (training houses): it uses the world's own family."""

from __future__ import annotations

import pytest

from etp_rl.config.pretrain import PretrainSource
from etp_rl.stages.pretrain import validation_source


def test_family_sources_are_kept_and_files_map_to_their_task_family():
    fam = PretrainSource(name="rxr", task_id=2)
    assert validation_source(fam) is fam
    for task, name in ((1, "r2r"), (2, "rxr"), (3, "r2r")):
        v = validation_source(PretrainSource(name="p", task_id=task, path="p_train.json.gz", max_episodes=150))
        assert (v.name, v.task_id, v.path) == (name, task, None)


if __name__ == "__main__":
    pytest.main([__file__])
