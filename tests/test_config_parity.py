"""Config key = constructor kwarg: rft.loss <-> GRPOLoss, rft.advantage <-> GroupAdvantage,
env <-> TopoNavEnv knobs; and every default config composes."""

from __future__ import annotations

import dataclasses
import inspect

import pytest
from hydra import compose, initialize_config_module

import etp_rl.config  # noqa: F401
from etp_rl.config import AdvantageConfig, GRPOLossConfig
from etp_rl.objectives import GroupAdvantage, GRPOLoss


def _kwargs(fn, skip=()):
    sig = inspect.signature(fn)
    return {n: p.default for n, p in sig.parameters.items()
            if p.kind == p.KEYWORD_ONLY and n not in skip}


@pytest.mark.parametrize("schema, cls, skip", [
    (GRPOLossConfig, GRPOLoss.__init__, ()),
    (AdvantageConfig, GroupAdvantage.__init__, ("group_size", "group_id_key", "returns_key", "reward_key",
                                                 "advantage_key", "mask_key", "traj_ids_key")),
])
def test_schema_fields_equal_constructor_kwargs(schema, cls, skip):
    fields = {f.name: f.default for f in dataclasses.fields(schema)}
    assert fields == _kwargs(cls, skip)


@pytest.mark.parametrize("overrides", [[], ["stage=rft", "rft=improved"], ["rft=reference"], ["model=paper"],
                                       ["env=r2r_graph", "stage=sft"], ["stage=sft", "sft=improved"]])
def test_configs_compose(overrides):
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=overrides)
    assert cfg.stage.name in ("pipeline", "rft", "sft")
    assert set(cfg.rft.loss) == set(_kwargs(GRPOLoss.__init__))
    improved = "sft=improved" in overrides
    assert (cfg.sft.student_action, cfg.sft.teacher_min) == (("argmax", 0.3) if improved else ("sample", 0.0))


@pytest.mark.parametrize("ablation, expected", [
    ("sample_dropout", {"dropout_in_sampling": True, "dropout_in_frozen": False}),
    ("frozen_dropout", {"dropout_in_sampling": False, "dropout_in_frozen": True}),
    ("temperature_scaling", {"temperature": 2.0, "temperature_end": 1.0}),
    ("multi_epoch", {"update_epochs": 2}),
])
def test_grpo_ablation_flips_one_setting_of_the_recipe(ablation, expected):
    """``grpo_ablation=<switch>`` changes only its own keys of the chosen rft preset."""
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        base = compose("config", overrides=["stage=rft", "rft=improved"])
        cfg = compose("config", overrides=["stage=rft", "rft=improved", f"grpo_ablation={ablation}"])
    changed = {k for k in cfg.rft if cfg.rft[k] != base.rft[k]}
    assert {k: cfg.rft[k] for k in expected} == expected
    assert changed == {k for k in expected if base.rft[k] != expected[k]}


def test_improved_long_is_the_measured_recipe():
    """``rft=improved_long`` composes to exactly the overrides of the runs in benchmarks/README.md §1d (plus
    ``select_metric=last``: best.pt is their final checkpoint), and a command-line ``reward=`` still wins."""
    recipe = ["rft=improved", "rft.num_groups=4", "rft.eval_episodes=150", "rft.optim.lr=5e-5",
              "rft.joint_update=true", "rft.num_iters=800", "rft.eval_every=50", "rft.temperature=0.5",
              "reward=success_only", "rft.select_metric=last"]
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        preset = compose("config", overrides=["stage=rft", "rft=improved_long"])
        spelled = compose("config", overrides=["stage=rft", *recipe])
        other = compose("config", overrides=["stage=rft", "rft=improved_long", "reward=reference"])
    assert preset == spelled
    assert preset.env.reward.name == "success" and other.env.reward.name == "r2r"


if __name__ == "__main__":
    pytest.main([__file__])
