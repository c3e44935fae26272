"""Data-parallel training over processes (``torchrun``): gloo on CPU, NCCL on GPUs.

We average gradients explicitly after ``backward()`` (what ``DistributedDataParallel`` does, without wrapping
the planner, which TorchRL's functional losses call through their own parameter copies). The global batch
(envs, groups) is fixed by the config and split across ranks, so one process and four give the same batch;
only rank 0 evaluates, logs and writes checkpoints.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable

import torch
import torch.distributed as dist
from torch import nn

__all__ = ["init_distributed", "rank", "world_size", "is_main", "average_gradients", "broadcast_module", "shard",
           "barrier"]

log = logging.getLogger(__name__)


def init_distributed(device: torch.device | str | None = None) -> tuple[int, int]:
    """Join the process group when launched by ``torchrun`` (``WORLD_SIZE`` > 1); returns (rank, world size).

    ``device`` is this rank's learner device: on a GPU (``cuda:LOCAL_RANK``) the rank binds to it and joins with
    NCCL; on the CPU with gloo. None: NCCL when CUDA is available, else gloo.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        on_gpu = torch.cuda.is_available() if device is None else torch.device(device).type == "cuda"
        backend = "nccl" if on_gpu else "gloo"
        if on_gpu:
            gpu = torch.device(device) if device is not None else torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
            torch.cuda.set_device(gpu)
            dist.init_process_group(backend, device_id=gpu)
        else:
            dist.init_process_group(backend)
        log.info("rank %d of %d joined (%s)", dist.get_rank(), world, backend)
    return rank(), world_size()


def rank() -> int:
    return dist.get_rank() if dist.is_initialized() else 0


def world_size() -> int:
    return dist.get_world_size() if dist.is_initialized() else 1


def is_main() -> bool:
    return rank() == 0


def barrier() -> None:
    if dist.is_initialized():
        dist.barrier()


def shard(global_count: int, what: str) -> int:
    """This rank's share of ``global_count`` (must divide evenly, so the global batch is the same for any W)."""
    w = world_size()
    if global_count % w:
        raise ValueError(f"{what}={global_count} must be a multiple of the number of processes ({w})")
    return global_count // w


@torch.no_grad()
def average_gradients(params: Iterable[nn.Parameter]) -> None:
    """All-reduce-mean the ``.grad`` of ``params`` across ranks (no-op in one process).

    Parameters without a gradient are skipped (every rank runs the same code path, so they agree on which).
    """
    if not dist.is_initialized():
        return
    w = dist.get_world_size()
    for p in params:
        if p.grad is None:
            continue
        dist.all_reduce(p.grad)
        p.grad.div_(w)


@torch.no_grad()
def broadcast_module(module: nn.Module) -> None:
    """Copy rank 0's parameters and buffers to every rank (identical start)."""
    if not dist.is_initialized():
        return
    for t in list(module.parameters()) + list(module.buffers()):
        dist.broadcast(t.data, 0)
