"""Time per loss forward+backward: etp-rl GRPOLoss vs TorchRL ClipPPOLoss (critic-free), same actor and batch.

Actor: a 2x64 MLP over 32-d observations, MaskedCategorical over 16 actions (random legal masks).
The batch holds stored log-probs and a given advantage. Variants timed, interleaved in random order
each repetition (the machine is shared; medians are reported):

- ``ppo``: ``ClipPPOLoss(actor, critic_network=None, entropy_coeff=0)`` (computes the entropy, as ours does);
- ``grpo_nokl``: ``GRPOLoss(actor, kl_to_ref_coeff=None, aggregation="step_mean")`` — the same work;
- ``grpo_k3``: ``GRPOLoss(actor, aggregation="step_mean")`` — plus the frozen-reference forward and k3 KL;
- ``grpo_k3_stored``: the same with ``ref_log_prob`` already in the batch (no reference forward);
- ``grpo_default``: ``GRPOLoss(actor)`` on the ``[N, T]`` layout (k3, step_then_time);
- ``grpo_exact``: ``GRPOLoss(actor, kl_estimator="exact", aggregation="step_mean")``.

    python benchmarks/bench_grpo_loss.py            # batch sizes 1024 and 16384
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


def make_batch(actor: ProbabilisticActor, n: int) -> TensorDict:
    td = TensorDict(obs=torch.randn(n // T, T, OBS), action_mask=torch.rand(n // T, T, K) < 0.7,
                    batch_size=[n // T, T])
    td["action_mask"][..., 0] = True
    with torch.no_grad():
        td = actor(td)
    td["action_log_prob"] = td["action_log_prob"] + 0.1 * torch.randn(td.shape)
    td["advantage"] = torch.randn(*td.shape, 1)
    return td


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", type=int, nargs="+", default=[1024, 16384])
    p.add_argument("--reps", type=int, default=60)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    actor = make_actor()
    losses = {
        "ppo": ClipPPOLoss(actor, critic_network=None, entropy_coeff=0.0),
        "grpo_nokl": GRPOLoss(actor, kl_to_ref_coeff=None, aggregation="step_mean"),
        "grpo_k3": GRPOLoss(actor, aggregation="step_mean"),
        "grpo_k3_stored": GRPOLoss(actor, aggregation="step_mean"),
        "grpo_default": GRPOLoss(actor),
        "grpo_exact": GRPOLoss(actor, kl_estimator="exact", aggregation="step_mean"),
    }
    print(f"load average before: {os.getloadavg()}, torch threads {torch.get_num_threads()}")
    for n in args.sizes:
        padded = make_batch(actor, n)
        flat = padded.reshape(-1)
        data = {name: (padded if name == "grpo_default" else flat) for name in losses}
        stored = flat.clone()
        with torch.no_grad():  # reference log-probs written at collection time: no reference forward in the loss
            stored["ref_log_prob"] = actor.get_dist(stored).log_prob(stored["action"])
        data["grpo_k3_stored"] = stored
        times: dict[str, list[float]] = {name: [] for name in losses}
        for rep in range(args.reps + 5):
            order = list(losses)
            random.shuffle(order)
            for name in order:
                actor.zero_grad(set_to_none=True)
                t0 = time.perf_counter()
                out = losses[name](data[name])
                total = sum(v for k, v in out.items() if k.startswith("loss_"))
                total.backward()
                dt = time.perf_counter() - t0
                if rep >= 5:  # warm-up
                    times[name].append(dt)
        med = {name: statistics.median(v) for name, v in times.items()}
        print(f"batch {n} steps ({n // T} x {T}):")
        for name, m in med.items():
            print(f"  {name:13s} {1e3 * m:8.3f} ms   ratio to ppo {m / med['ppo']:.2f}x")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
