"""A fast analytic world for stage tests: registers ``env.name=box`` (tests/envs/_box_sim.py) in ``WORLDS``."""

from __future__ import annotations

import sys
from pathlib import Path

from hydra import compose, initialize_config_module

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "envs"))

from _box_sim import BoxSim, box_episodes  # noqa: E402

import etp_rl.config  # noqa: E402,F401
from etp_rl.data.vlnce_files import EpisodeFile  # noqa: E402
from etp_rl.envs import EpisodeSet, factory  # noqa: E402
from etp_rl.envs.world import WorldParts, WorldSpec  # noqa: E402
from etp_rl.runtime import MetricsLogger  # noqa: E402
from etp_rl.sim.base import SimSettings  # noqa: E402

SPLIT_SIZES = {"train": 40, "val_seen": 8, "val_unseen": 8}
SPLIT_SEEDS = {"train": 0, "val_seen": 1, "val_unseen": 2}


def _box_load(c, split):
    return EpisodeFile(episodes=box_episodes(SPLIT_SIZES[split], seed=SPLIT_SEEDS[split]))


def _box_build(c, split, index, tokenizer):
    return WorldParts(BoxSim(c.num_envs, SimSettings(image_size=24)),
                      EpisodeSet.build([split.episodes[i] for i in index], max_text_len=c.max_text_len, gt=split.gt,
                                       tokenizer=tokenizer))


factory.WORLDS["box"] = WorldSpec(_box_load, _box_build)


def box_cfg(stage: str, run_dir: Path, *overrides: str):
    """The composed root config for ``stage`` on the box world with tiny budgets."""
    base = [f"stage={stage}", "env.name=box", "env.max_steps=5", "env.max_ghosts=24", f"+run_dir={run_dir}",
            "model.hidden_size=32", "model.ffn_size=64", "model.num_text_layers=1", "model.num_dpft_layers=1"]
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        return compose("config", overrides=base + list(overrides))


def build_env(*args, **kwargs):
    """``etp_rl.stages.common.build_env`` by a name that worker processes (collector workers, Ray actors) can
    unpickle: importing this module there registers the box world first. PYTHONPATH must hold tests/stages."""
    from etp_rl.stages.common import build_env as build  # noqa: PLC0415

    return build(*args, **kwargs)


def interrupt_after(monkeypatch, n_rows: int) -> None:
    """Kill the stage (KeyboardInterrupt) right after its ``n_rows``-th metrics row."""
    orig = MetricsLogger.log
    count = {"n": 0}

    def log(self, row):
        orig(self, row)
        count["n"] += 1
        if count["n"] == n_rows:
            raise KeyboardInterrupt("simulated kill")

    monkeypatch.setattr(MetricsLogger, "log", log)


def kill_eval_after(monkeypatch, n_rows: int) -> None:
    """Kill ``stage=eval`` (KeyboardInterrupt) right after its ``n_rows``-th episode row is written."""
    import etp_rl.stages.evaluate as ev

    orig = ev.evaluate

    def killed(env, policy, on_episode=None, **kw):
        calls = {"n": 0}

        def cb(row, env_):
            on_episode(row, env_)
            calls["n"] += 1
            if calls["n"] == n_rows:
                raise KeyboardInterrupt("simulated kill")

        return orig(env, policy, on_episode=cb, **kw)

    monkeypatch.setattr(ev, "evaluate", killed)
