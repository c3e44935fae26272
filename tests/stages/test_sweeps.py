"""Parallel Hydra sweeps: the joblib launcher runs 2 jobs at once (their logged spans overlap), each with its
torch threads capped; submitit's local executor (the Slurm launcher's code path) runs a 2-job sweep; both
sweeps tabulate with ``etp_rl.tabulate``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import pytest

from etp_rl.tabulate import collect

HERE = Path(__file__).resolve().parent
BOX = ("env.name=box", "env.max_steps=5", "env.max_ghosts=24", "model.hidden_size=32", "model.ffn_size=64",
       "model.num_text_layers=1", "model.num_dpft_layers=1", "stage=sft", "sft.num_iters=2", "sft.num_envs=4",
       "sft.eval_every=2", "sft.eval_episodes=2", "device=cpu")
STAMP = re.compile(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]")


def _sweep(tmp_path: Path, *launcher: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), str(HERE.parent / "envs"),
                                                        os.environ.get("PYTHONPATH", "")])}
    env.pop("OMP_NUM_THREADS", None)  # the launcher's cap must set it
    cmd = [sys.executable, str(HERE / "_sweep_app.py"), "-m", *launcher, *BOX, "seed=0,1",
           f"hydra.sweep.dir={tmp_path}"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=500, env=env, cwd=tmp_path.parent)
    assert res.returncode == 0, res.stderr[-3000:]
    return res


def _span(log: Path) -> tuple[datetime, datetime, str]:
    lines = log.read_text().splitlines()
    stamps = [datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f") for ln in lines if (m := STAMP.match(ln))]
    return stamps[0], stamps[-1], "\n".join(lines)


def test_joblib_sweep_runs_jobs_in_parallel_and_tabulates(tmp_path):
    sweep = tmp_path / "joblib"
    _sweep(sweep, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    (s0, e0, log0), (s1, e1, log1) = (_span(sweep / j / "_sweep_app.log") for j in ("0", "1"))
    assert "stage sft finished" in log0 and "stage sft finished" in log1
    assert s0 < e1 and s1 < e0, (s0, e0, s1, e1)  # the two jobs ran at the same time
    cores = len(os.sched_getaffinity(0))
    threads = max(1, cores // 2)
    assert f"{threads} torch threads" in log0 and f"{threads} torch threads" in log1  # capped per job
    rows = collect(sweep)
    assert [r["seed"] for r in rows] == ["0", "1"] and all(r["iterations"] == 2 for r in rows)
    assert all(r["eval/success"] is not None for r in rows)


def test_submitit_local_runs_a_two_job_sweep(tmp_path):
    pytest.importorskip("submitit")
    sweep = tmp_path / "submitit"
    _sweep(sweep, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=8")
    rows = collect(sweep)
    assert [r["seed"] for r in rows] == ["0", "1"] and all(r["iterations"] == 2 for r in rows)
    assert "1 torch threads" in (sweep / "0" / "_sweep_app.log").read_text()  # cpus_per_task=1
    assert list((sweep / ".submitit").iterdir())  # submitit's own job folders


def test_slurm_launcher_config_composes():
    from hydra import compose, initialize_config_module

    import etp_rl.config  # noqa: F401

    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    with initialize_config_module(version_base=None, config_module="etp_rl.conf"):
        cfg = compose("config", overrides=["hydra/launcher=submitit_slurm", "hydra.launcher.partition=gpu"],
                      return_hydra_config=True)
    la = cfg.hydra.launcher
    assert la._target_.endswith("SlurmLauncher") and la.partition == "gpu"
    assert (la.gpus_per_node, la.cpus_per_task, la.timeout_min) == (1, 8, 240)
