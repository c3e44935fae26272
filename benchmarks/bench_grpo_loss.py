"""Time per loss forward+backward: etp-rl GRPOLoss vs TorchRL ClipPPOLoss (critic-free), same actor and batch.

Actor: a 2x64 MLP over 32-d observations, MaskedCategorical over 16 actions (random legal masks).
The batch holds stored log-probs and a given advantage. Variants timed, interleaved in random order
each repetition (the machine is shared; medians are reported):

- ``ppo``: ``ClipPPOLoss(actor, critic_network=None, entropy_coeff=0)`` (computes the entropy, as ours does);
- ``grpo_nokl``: ``GRPOLoss(actor, kl_to_ref_coeff=None)`` — the same work;
- ``grpo_k3_stored``: ``GRPOLoss(actor)`` (k3 KL) with ``ref_log_prob`` stored once per batch by
  ``loss.compute_ref_log_prob(batch)`` (the documented path: no reference forward in the epochs);
- ``grpo_k3``: ``GRPOLoss(actor)`` with the frozen reference run inside every loss call;
- ``grpo_padded``: ``GRPOLoss(actor)`` on the ``[N, T]`` layout with a ``("collector", "mask")``, stored ref;
- ``grpo_step_then_time``: ``GRPOLoss(actor, aggregation="step_then_time")`` on ``[N, T]``, stored ref;
- ``grpo_exact``: ``GRPOLoss(actor, kl_estimator="exact")`` (always runs the reference).

``compute_ref_log_prob`` itself (one no-grad reference forward per collected batch) is timed too and
reported per batch: spread over mu update epochs it adds 1/mu of its time to each epoch.

    python benchmarks/bench_grpo_loss.py                 # 4,096 transitions
    python benchmarks/bench_grpo_loss.py --sizes 1024 4096 16384
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MaskedCategorical, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss

from etp_rl.objectives import GRPOLoss

OBS, K, T = 32, 16, 16


def make_actor() -> ProbabilisticActor:
    net = nn.Sequential(nn.Linear(OBS, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, K))
    body = TensorDictModule(net, in_keys=["obs"], out_keys=["logits"])
    return ProbabilisticActor(body, in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
                              distribution_class=MaskedCategorical, return_log_prob=True)


def make_batch(actor: ProbabilisticActor, n: int, t: int = T) -> TensorDict:
    td = TensorDict(obs=torch.randn(n // T, t, OBS), action_mask=torch.rand(n // T, t, K) < 0.7,
                    batch_size=[n // T, t])
    td["action_mask"][..., 0] = True
    with torch.no_grad():
        td = actor(td)
    td["action_log_prob"] = td["action_log_prob"] + 0.1 * torch.randn(td.shape)
    td["advantage"] = torch.randn(*td.shape, 1)
    return td


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", type=int, nargs="+", default=[4096])
    p.add_argument("--reps", type=int, default=60)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    actor = make_actor()
    losses = {
        "ppo": ClipPPOLoss(actor, critic_network=None, entropy_coeff=0.0),
        "grpo_nokl": GRPOLoss(actor, kl_to_ref_coeff=None),
        "grpo_k3_stored": GRPOLoss(actor),
        "grpo_k3": GRPOLoss(actor),
        "grpo_padded": GRPOLoss(actor),
        "grpo_step_then_time": GRPOLoss(actor, aggregation="step_then_time"),
        "grpo_exact": GRPOLoss(actor, kl_estimator="exact"),
    }
    print(f"load average before: {os.getloadavg()}, torch threads {torch.get_num_threads()}")
    for n in args.sizes:
        flat = make_batch(actor, n).reshape(-1)  # n transitions
        # the [N, T] layout of n valid transitions, ragged: every other trajectory has 12 of 20 steps valid
        padded = make_batch(actor, n, t=T + 4)
        padded["collector", "mask"] = torch.ones(padded.shape, dtype=torch.bool)
        padded["collector", "mask"][::2, T - 4:] = False
        assert int(padded["collector", "mask"].sum()) == n
        stored, padded_stored = flat.clone(), padded.clone()
        losses["grpo_k3_stored"].compute_ref_log_prob(stored)
        losses["grpo_padded"].compute_ref_log_prob(padded_stored)
        data = {name: flat for name in losses}
        data.update(grpo_k3_stored=stored, grpo_padded=padded_stored, grpo_step_then_time=padded_stored)
        times: dict[str, list[float]] = {name: [] for name in [*losses, "compute_ref_log_prob"]}
        for rep in range(args.reps + 5):
            order = [*losses, "compute_ref_log_prob"]
            random.shuffle(order)
            for name in order:
                actor.zero_grad(set_to_none=True)
                t0 = time.perf_counter()
                if name == "compute_ref_log_prob":
                    losses["grpo_k3_stored"].compute_ref_log_prob(flat.clone())
                else:
                    out = losses[name](data[name])
                    total = sum(v for k, v in out.items() if k.startswith("loss_"))
                    total.backward()
                dt = time.perf_counter() - t0
                if rep >= 5:  # warm-up
                    times[name].append(dt)
        med = {name: statistics.median(v) for name, v in times.items()}
        print(f"batch of {n} transitions (flat; the [N, T] variants: {tuple(padded.shape)} with {n} valid):")
        for name, m in med.items():
            print(f"  {name:20s} {1e3 * m:8.3f} ms   ratio to ppo {m / med['ppo']:.2f}x")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
