"""Stage 3: online GRPO RFT, docs/reference.md §8. Reference values are the defaults."""

from __future__ import annotations

from dataclasses import dataclass, field

from .optim import OptimConfig
from .sft import SCORE_METRIC

__all__ = ["RFTConfig", "GRPOLossConfig", "AdvantageConfig"]


@dataclass
class GRPOLossConfig:
    """Exactly the keyword arguments of ``etp_rl.objectives.GRPOLoss`` (a test checks the parity)."""

    clip_epsilon: float = 0.2
    """PPO clip ε (reference 0.2); TRL: ``epsilon``."""
    clip_epsilon_high: float | None = None
    """Asymmetric upper bound (DAPO); null = symmetric. TRL: ``epsilon_high``."""
    kl_to_ref_coeff: float = 0.04
    """β, reference 0.04 (launch scripts; yaml said 0.01). TRL: ``beta``."""
    kl_estimator: str = "k3_taken"
    """k3_taken (reference: k3 at the taken action) | exact (full categorical KL over legal actions)."""
    aggregation: str = "step_mean"
    """step_mean | trajectory_mean | step_then_time (docs/reference.md §8.3; rft/default.yaml and rft/reference.yaml
    select it) | none."""
    entropy_coeff: float = 0.0
    samples_mc_entropy: int = 1
    """Monte-Carlo samples for an entropy without closed form."""
    kl_mask_threshold: float | None = None
    """Per-step trust region: drop steps with 0.5 (log pi - log pi_old)^2 above it; null = off."""
    kl_to_inference_coeff: float | None = None
    """k3 KL towards the sampling policy; null = off."""
    reduction: str | None = None
    """mean (null) | sum | none."""


@dataclass
class AdvantageConfig:
    scale_rewards: str = "group"
    """group: (R - mean_G)/(std_G + eps) (reference) | batch | none."""
    drop_zero_std_groups: bool = False
    """Drop all-equal groups (DAPO-style); reference keeps them (A = 0)."""
    unbiased_std: bool = False
    """Reference: population std (ddof 0)."""
    eps: float = 1e-8
    reward_to_go: bool = False
    """Per-step group-relative reward-to-go instead of one advantage per trajectory (reference: False)."""
    gamma: float = 1.0
    """Discount of the reward-to-go (only with reward_to_go)."""


@dataclass
class RFTConfig:
    num_iters: int = 10
    """Iterations (reference 500 for R2R)."""
    group_size: int = 8
    """G: rollouts per episode (reference 8)."""
    num_groups: int = 2
    """Groups per iteration (reference 32 = 8 envs x 4 GPUs)."""
    update_epochs: int = 1
    """μ, passes over each batch (reference 1; yaml said 4)."""
    temperature: float = 1.0
    """Sampling temperature on the logits (reference: constant 1; its T_start/T_end keys were dead)."""
    temperature_end: float | None = None
    """Temperature at the last iteration, linear from ``temperature`` (the paper's "+ Temperature Scaling"
    ablation: 2 -> 1); null = constant."""
    dropout_in_sampling: bool = True
    """Dropout active while sampling rollouts (reference True)."""
    dropout_in_frozen: bool = True
    """Dropout active inside frozen modules during updates (reference True)."""
    trainable: list[str] = field(default_factory=lambda: ["dpft", "refine", "sap_head"])
    """Reference: DPFT + refinement + SAP head only."""
    rollout_grad_reduce: str = "sum"
    """sum over the G rollouts (reference) | mean."""
    joint_update: bool = False
    """One loss call on the whole [groups*G, T] batch instead of one per rollout index s (the reference's loop).
    Needs ``loss.aggregation=trajectory_mean``, where both give the same loss (the G slices hold equally many
    trajectories); fewer, larger planner calls and one text encoding per instruction instead of G."""
    train_subset: str = "rft"
    """The 10 % of training episodes disjoint from SFT's 90 %."""
    eval_every: int = 5
    eval_split: str = "val_seen"
    eval_episodes: int = 40
    select_metric: str = SCORE_METRIC
    """best.pt = the checkpoint with the highest score: metric names joined by "+" (sr, spl, ndtw, sdtw, osr), or
    "last" (no selection: best.pt is the newest checkpoint; eval/score is still SR + SPL)."""
    loss: GRPOLossConfig = field(default_factory=GRPOLossConfig)
    advantage: AdvantageConfig = field(default_factory=AdvantageConfig)
    optim: OptimConfig = field(
        default_factory=lambda: OptimConfig(lr=2e-5, warmup_steps=0, decay="cosine", min_lr_ratio=0.25,
                                            max_grad_norm=2.0)
    )
    """Reference: lr 2e-5, no warm-up, cosine to 0.25, clip 2.0.

    The reward (form, 1.5 m success radius, distance scale/clip) is ``env.reward``: it is part of the env.
    """
