"""The light distribution etp-rl-grpo (packaging/etp-rl-grpo): its modules import nothing beyond torch, tensordict,
torchrl and the standard library, and importing GRPOLoss / GroupAdvantage / group_rollout pulls no VLN stack."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIGHT = ROOT / "packaging" / "etp-rl-grpo"
MODULES = [line.strip() for line in (LIGHT / "modules.txt").read_text().splitlines()
           if line.strip() and not line.startswith("#")]
ALLOWED_THIRD_PARTY = {"torch", "tensordict", "torchrl"}
HEAVY = ["numba", "h5py", "transformers", "matplotlib", "hydra", "omegaconf", "gymnasium", "scipy", "networkx",
         "PIL", "fastdtw", "dtw"]  # (tqdm is imported by torchrl itself when installed)


def _source(module: str) -> Path:
    base = ROOT / "src" / module.replace(".", "/")
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def _imports(module: str) -> set[str]:
    """Absolute names of everything ``module`` imports (relative imports resolved)."""
    path = _source(module)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                # "from . import x" imports submodules x; "from .m import y" imports module m
                names |= {f"{target}.{a.name}" for a in node.names} if node.module is None else {target}
            else:
                names.add(node.module)
    return names


def test_light_modules_import_only_torch_tensordict_torchrl_and_each_other():
    assert {"etp_rl.objectives.grpo", "etp_rl.objectives.group_advantage", "etp_rl.collectors.group_rollout"} <= set(MODULES)
    for module in MODULES:
        assert _source(module).is_file(), module
        for name in _imports(module):
            top = name.split(".")[0]
            if top == "etp_rl":
                assert name in MODULES, f"{module} imports {name}, which is not in packaging/etp-rl-grpo/modules.txt"
            else:
                assert top in ALLOWED_THIRD_PARTY or top in sys.stdlib_module_names or top == "__future__", (
                    f"{module} imports {name}: the light distribution depends only on torch, tensordict, torchrl")


def test_light_import_path_pulls_no_heavy_package():
    code = (
        "import json, sys\n"
        "from etp_rl.objectives import GRPOLoss, DAPOLoss, CISPOLoss, GroupAdvantage, group_advantage\n"
        "from etp_rl.collectors import group_rollout, GroupRollout, flatten_trajectories\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_light_distribution_metadata():
    text = (LIGHT / "pyproject.toml").read_text()
    assert 'name = "etp-rl-grpo"' in text
    assert 'dependencies = ["torch==2.13.0", "torchrl==0.15.0", "tensordict==0.15.7"]' in text
    main = (ROOT / "pyproject.toml").read_text()
    for pin in ("torch==2.13.0", "torchrl==0.15.0", "tensordict==0.15.7"):
        assert f'"{pin}"' in main  # the same pins as the full distribution
