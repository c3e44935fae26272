"""What bit-exact golden rollout files depend on besides the code: the float kernels of this machine.

torch picks its CPU kernels by the instruction set (``torch.backends.cpu.get_cpu_capability()``: AVX2, AVX512,
...) and numba compiles for the host CPU model (``llvmlite.binding.get_host_cpu_name()``: icelake-server,
sapphirerapids, ...; two CPUs of one torch capability can differ here), so the same code rounds some float sums
differently on another CPU or another torch / numba / numpy build. Golden files store this signature (key
``"_kernels"``); a machine with another one cannot reproduce them bit for bit, and the golden test skips there,
saying so (the reference-vs-backend tests beside it still run everywhere).
"""

from __future__ import annotations

import platform
from typing import Any

import llvmlite.binding
import numba
import numpy
import pytest
import torch

KEY = "_kernels"


def kernel_signature() -> dict[str, str]:
    return {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "numba": numba.__version__, "numpy": numpy.__version__, "machine": platform.machine(),
            "cpu": llvmlite.binding.get_host_cpu_name()}


def skip_unless_recorded_here(golden: dict[str, Any], name: str) -> None:
    """Skip (with both signatures) when ``golden`` was recorded with other float kernels than this machine's."""
    then, now = golden.get(KEY), kernel_signature()
    if then is not None and then != now:
        pytest.skip(f"{name} was recorded with kernels {then}; this machine has {now}: bit-exact records cannot "
                    f"match (regenerate the file here to compare; see the module docstring)")
