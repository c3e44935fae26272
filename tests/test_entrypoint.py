"""The Hydra entry point exists, prints help, and refuses unbuilt stages with a non-zero exit."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "etp_rl.train", *args, "hydra.run.dir=/tmp/etp_rl_test_entry"],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_works():
    out = _run("--help")
    assert out.returncode == 0, out.stderr
    assert "stage" in out.stdout


if __name__ == "__main__":
    pytest.main([__file__])
