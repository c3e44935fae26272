"""Where the learner runs: the root ``device`` setting and the few rules that follow from it.

The planner, the losses, the optimiser and the update batches live on ``device``; the simulators, the
topological map and the expert stay on the env's device (the CPU). Observations cross between the two once per
step through TorchRL's own arguments: ``Collector(policy_device=, env_device=, storing_device=)`` and
``env.rollout(auto_cast_to_device=True, storing_device=)`` (``rollout_kwargs``), never through ``.to()`` calls
in the stage loops. Checkpoints hold CPU tensors only (``to_cpu``) and are loaded with ``map_location``, so a
run started on one device resumes on another.
"""

from __future__ import annotations

import logging
import os
import re
from collections import OrderedDict
from typing import Any

import torch

__all__ = ["DEVICE_CHOICES", "resolve_device", "rollout_kwargs", "collector_device_kwargs", "precision_for_device",
           "to_cpu", "cap_threads", "launcher_threads"]

log = logging.getLogger(__name__)

DEVICE_CHOICES = "auto | cpu | cuda | cuda:N"
_CUDA_N = re.compile(r"cuda:(\d+)$")


def resolve_device(spec: str | None = "auto", *, key: str = "device") -> torch.device:
    """``auto`` (CUDA when available, else CPU), ``cpu``, ``cuda`` or ``cuda:N`` -> a ``torch.device``.

    Under ``torchrun`` (``WORLD_SIZE`` > 1) ``cuda`` / ``auto`` give each rank its own GPU, ``cuda:LOCAL_RANK``.
    Raises ``ValueError`` naming ``key`` and the allowed values for anything else, or for CUDA without a GPU.
    """
    s = "auto" if spec is None else str(spec).strip().lower()
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if s == "cpu":
        return torch.device("cpu")
    if s == "auto":
        s = "cuda" if torch.cuda.is_available() else "cpu"
        if s == "cpu":
            return torch.device("cpu")
    m = _CUDA_N.match(s)
    if s != "cuda" and m is None:
        raise ValueError(f"{key}={spec!r} is not a device; allowed: {DEVICE_CHOICES}")
    if not torch.cuda.is_available():
        raise ValueError(f"{key}={spec!r} asks for CUDA, but torch {torch.__version__} sees no GPU "
                         f"(torch.cuda.is_available() is False); use {key}=cpu or {key}=auto")
    count = torch.cuda.device_count()
    if m is not None:
        index = int(m.group(1))
        if world > 1:
            raise ValueError(f"{key}={spec!r} under torchrun ({world} processes) would put every rank on one GPU; "
                             f"use {key}=cuda (rank r takes cuda:LOCAL_RANK)")
    else:
        index = local_rank if world > 1 else torch.cuda.current_device()
    if index >= count:
        raise ValueError(f"{key}={spec!r}: GPU {index} does not exist ({count} visible: cuda:0..cuda:{count - 1})")
    return torch.device("cuda", index)


def rollout_kwargs(storing_device: torch.device | str | None = None) -> dict[str, Any]:
    """Keyword arguments of ``env.rollout`` that cross observations to the policy's device and actions back
    once per step (TorchRL's ``auto_cast_to_device``); ``storing_device`` is where the trajectory is stacked
    (None: the env's device)."""
    return {"auto_cast_to_device": True, "storing_device": storing_device}


def collector_device_kwargs(policy_device: torch.device, env_device: torch.device | str = "cpu",
                            storing_device: torch.device | None = None) -> dict[str, Any]:
    """``Collector`` keyword arguments: the policy runs on ``policy_device``, the env on ``env_device``, batches
    are stored on ``storing_device`` (default: the policy's, where the update runs)."""
    return {"policy_device": torch.device(policy_device), "env_device": torch.device(env_device),
            "storing_device": torch.device(storing_device if storing_device is not None else policy_device)}


def precision_for_device(model_cfg: dict[str, Any], device: torch.device) -> dict[str, Any]:
    """The model config with the CPU-only speed paths switched off on a GPU.

    ``bf16_inference`` / ``bf16_training`` (cached bf16 weight copies) exist to beat autocast on a CPU; on CUDA
    autocast is the fast bf16 path, so either flag turns into ``autocast_bf16=true`` there (logged)."""
    if torch.device(device).type != "cuda":
        return model_cfg
    cpu_paths = [k for k in ("bf16_inference", "bf16_training") if model_cfg.get(k)]
    if not cpu_paths:
        return model_cfg
    log.warning("device=%s: %s are CPU-only bf16 paths; using model.autocast_bf16=true instead",
                device, ", ".join(f"model.{k}" for k in cpu_paths))
    return {**model_cfg, **{k: False for k in cpu_paths}, "autocast_bf16": True}


def to_cpu(obj: Any) -> Any:
    """``obj`` (nested dicts / lists / tuples of tensors and other values) with every tensor on the CPU.

    CPU tensors are kept as they are (no copy); dict types and a state dict's ``_metadata`` are kept."""
    if isinstance(obj, torch.Tensor):
        return obj if obj.device.type == "cpu" else obj.detach().cpu()
    if isinstance(obj, dict):
        cls = type(obj) if type(obj) in (dict, OrderedDict) else dict
        out = cls((k, to_cpu(v)) for k, v in obj.items())
        if hasattr(obj, "_metadata"):
            out._metadata = obj._metadata
        return out
    if isinstance(obj, list):
        return [to_cpu(v) for v in obj]
    if isinstance(obj, tuple) and not hasattr(obj, "_fields"):
        return tuple(to_cpu(v) for v in obj)
    return obj


def cap_threads(num_threads: int | None) -> None:
    """Cap torch's intra-op threads (``num_threads``; None or 0: torch's default) and the env variables that
    OpenMP/MKL read in worker processes, so parallel sweep jobs on one machine do not oversubscribe its cores."""
    if not num_threads:
        return
    n = int(num_threads)
    torch.set_num_threads(n)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # read by worker processes started later
        os.environ.setdefault(var, str(n))


def launcher_threads() -> int | None:
    """Torch threads for one job of a parallel Hydra sweep: the machine's cores // ``hydra.launcher.n_jobs``
    (joblib; -1 = one job per core), or ``hydra.launcher.cpus_per_task`` (submitit); None outside such a sweep."""
    try:
        from hydra.core.hydra_config import HydraConfig  # noqa: PLC0415

        launcher = HydraConfig.get().launcher
    except Exception:  # not under @hydra.main (tests call the stages directly), or no launcher node
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if launcher.get("n_jobs") is not None:
        n = int(launcher.n_jobs)
        return max(1, cores // (cores if n <= 0 else n))
    if launcher.get("cpus_per_task"):
        return int(launcher.cpus_per_task)
    return None
