"""The observation contract between ``TopoNavEnv`` and the planner (docs/architecture.md §4.7).

Every step's observation is self-contained (Markov): it carries the whole current topological graph, so a
step can be re-scored later by a loss without the rest of its trajectory. Keys are written here once; the
env's specs and the planner's ``in_keys`` both import them.

Node layout along the N axis (``N = 1 + max_visited + max_ghosts``): index 0 is the STOP token, indices
``1 .. max_visited`` are visited-node slots (creation order), ``1 + max_visited ..`` are ghost slots. Unused
slots are padding (``node_mask`` False). Padding never changes the scores of real nodes.

| key | shape | dtype | meaning |
|---|---|---|---|
| ``("instruction","input_ids")`` | [B,L] | int64 | bert-base-uncased token ids, 0-padded |
| ``("instruction","attention_mask")`` | [B,L] | bool | real tokens |
| ``("instruction","task_id")`` | [B] | int64 | 1 R2R-style, 2 RxR-style, 3 augmented/LLM-annotated |
| ``("graph","rgb_feats")`` | [B,Nv,12,Fr] | float | frozen RGB feature of each view of each visited node's panorama |
| ``("graph","depth_feats")`` | [B,Nv,12,Fd] | float | frozen depth feature of each view |
| ``("graph","view_cand")`` | [B,Nv,12] | bool | view had a waypoint candidate (the "candidate flag") |
| ``("graph","ghost_obs")`` | [B,Ng,M,2] | int64 | (visited slot 0..Nv-1, view 0..11) observations making up each ghost; -1 pad |
| ``("graph","node_uid")`` | [B,Nv] | int64 | optional: an id per captured panorama (0 pad); equal ids have equal rgb/depth/view_cand rows |
| ``("graph","pos_fts")`` | [B,N,7] | float | [sin h, cos h, sin e, cos e, d_euclid/30, d_graph/30, hops/10] wrt current node & heading |
| ``("graph","pair_dist")`` | [B,N,N] | float | graph distances / 30 (STOP row/col 0), attention bias |
| ``("graph","step_ids")`` | [B,N] | int64 | visit step for visited nodes, 0 for STOP, ghosts and padding |
| ``("graph","node_mask")`` | [B,N] | bool | real tokens (STOP included) |
| ``action_mask`` | [B,N] | bool | legal actions: STOP and ghosts |
| ``expert_action`` | [B] | int64 | the expert's choice (always present) |
| ``episode_id`` / ``group_id`` | [B] | int64 | for grouping and logging |

``node_uid`` lets a consumer encode each panorama once: the planner encodes each distinct id once per call and,
across the grad-free calls of a rollout, keeps the embeddings of the ids it saw last (``PrecisionPlanner``).

The view-angle feature of view k ([sin h, cos h, 0, 1] with h the view heading relative to the agent heading
at capture) is the same for every node, so it is not stored; ``view_angle_features()`` builds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict

__all__ = [
    "INPUT_IDS", "ATTENTION_MASK", "TASK_ID", "RGB_FEATS", "DEPTH_FEATS", "VIEW_CAND", "GHOST_OBS",
    "POS_FTS", "PAIR_DIST", "STEP_IDS", "NODE_MASK", "NODE_UID", "ACTION_MASK", "EXPERT_ACTION", "EPISODE_ID", "GROUP_ID",
    "POS_FT_DIM", "ObsDims", "view_angle_features", "synthetic_observation",
]

INPUT_IDS = ("instruction", "input_ids")
ATTENTION_MASK = ("instruction", "attention_mask")
TASK_ID = ("instruction", "task_id")
RGB_FEATS = ("graph", "rgb_feats")
DEPTH_FEATS = ("graph", "depth_feats")
VIEW_CAND = ("graph", "view_cand")
GHOST_OBS = ("graph", "ghost_obs")
POS_FTS = ("graph", "pos_fts")
PAIR_DIST = ("graph", "pair_dist")
STEP_IDS = ("graph", "step_ids")
NODE_MASK = ("graph", "node_mask")
NODE_UID = ("graph", "node_uid")
ACTION_MASK = "action_mask"
EXPERT_ACTION = "expert_action"
EPISODE_ID = "episode_id"
GROUP_ID = "group_id"

POS_FT_DIM = 7
NUM_VIEWS = 12


@dataclass(frozen=True)
class ObsDims:
    """Padded sizes of one observation."""

    max_text_len: int = 150
    max_visited: int = 16
    max_ghosts: int = 48
    max_ghost_obs: int = 8
    rgb_dim: int = 128
    depth_dim: int = 32

    @property
    def num_nodes(self) -> int:
        return 1 + self.max_visited + self.max_ghosts

    @property
    def ghost_offset(self) -> int:
        return 1 + self.max_visited


def view_angle_features(num_views: int = NUM_VIEWS) -> torch.Tensor:
    """[12, 4] angle features of the panorama views: view k is 30k deg counter-clockwise of the agent.

    Encoded as in the reference (docs/reference.md §1): heading (1 - k/12)·2π, i.e. clockwise from the agent
    heading, elevation 0: ``[sin h, cos h, sin 0, cos 0]``.
    """
    k = torch.arange(num_views, dtype=torch.float32)
    h = (1 - k / num_views) * 2 * math.pi
    return torch.stack([h.sin(), h.cos(), torch.zeros_like(h), torch.ones_like(h)], -1)


def synthetic_observation(
    batch_size: int,
    dims: ObsDims = ObsDims(),
    *,
    num_visited: torch.Tensor | None = None,
    num_ghosts: torch.Tensor | None = None,
    text_len: torch.Tensor | None = None,
    vocab_size: int = 30522,
    generator: torch.Generator | None = None,
) -> TensorDict:
    """A random observation that satisfies the contract, for tests and benchmarks without an env.

    ``num_visited`` / ``num_ghosts`` / ``text_len`` are [B] counts (random if None; at least 1 visited node and
    1 ghost). Returns a TensorDict with batch size [B].
    """
    g = generator
    B, Nv, Ng, M, L = batch_size, dims.max_visited, dims.max_ghosts, dims.max_ghost_obs, dims.max_text_len
    N = dims.num_nodes
    if num_visited is None:
        num_visited = torch.randint(1, Nv + 1, (B,), generator=g)
    if num_ghosts is None:
        num_ghosts = torch.randint(1, Ng + 1, (B,), generator=g)
    if text_len is None:
        text_len = torch.randint(8, L + 1, (B,), generator=g)
    ar_v, ar_g, ar_l = torch.arange(Nv), torch.arange(Ng), torch.arange(L)
    vis_real = ar_v[None] < num_visited[:, None]  # [B,Nv]
    gh_real = ar_g[None] < num_ghosts[:, None]  # [B,Ng]
    attn = ar_l[None] < text_len[:, None]
    input_ids = torch.randint(1000, vocab_size, (B, L), generator=g) * attn
    input_ids[:, 0] = 101  # [CLS]
    node_mask = torch.cat([torch.ones(B, 1, dtype=torch.bool), vis_real, gh_real], 1)
    action_mask = torch.cat([torch.ones(B, 1, dtype=torch.bool), torch.zeros_like(vis_real), gh_real], 1)
    # ghost observations: each ghost seen from 1..M (visited node, view) pairs among real visited nodes
    n_obs = torch.randint(1, M + 1, (B, Ng), generator=g)
    obs_node = (torch.rand(B, Ng, M, generator=g) * num_visited[:, None, None]).long()
    obs_view = torch.randint(0, NUM_VIEWS, (B, Ng, M), generator=g)
    obs_real = (torch.arange(M)[None, None] < n_obs[..., None]) & gh_real[..., None]
    ghost_obs = torch.stack([obs_node, obs_view], -1).masked_fill(~obs_real[..., None], -1)
    view_cand = torch.zeros(B, Nv, NUM_VIEWS, dtype=torch.bool)
    bi = torch.arange(B)[:, None, None].expand(B, Ng, M)
    view_cand[bi[obs_real], obs_node[obs_real], obs_view[obs_real]] = True
    pos = torch.randn(B, N, 3, generator=g) * 5
    pair = torch.cdist(pos, pos) / 30
    pair = pair * node_mask[:, :, None] * node_mask[:, None, :]
    pair[:, 0, :] = 0
    pair[:, :, 0] = 0
    h = torch.rand(B, N, generator=g) * 2 * math.pi
    e = (torch.rand(B, N, generator=g) - 0.5) * 0.2
    d = torch.rand(B, N, generator=g) * 0.5
    pos_fts = torch.stack([h.sin(), h.cos(), e.sin(), e.cos(), d, d * 1.2, torch.rand(B, N, generator=g)], -1)
    pos_fts = pos_fts * node_mask[..., None]
    pos_fts[:, 0] = 0
    step_ids = torch.zeros(B, N, dtype=torch.long)
    step_ids[:, 1 : 1 + Nv] = (ar_v[None] + 1) * vis_real
    ghost_idx = torch.multinomial(gh_real.float(), 1, generator=g).squeeze(-1)
    expert = torch.where(torch.rand(B, generator=g) < 0.2, 0, dims.ghost_offset + ghost_idx)
    return TensorDict(
        {
            INPUT_IDS: input_ids,
            ATTENTION_MASK: attn,
            TASK_ID: torch.randint(1, 4, (B,), generator=g),
            RGB_FEATS: torch.randn(B, Nv, NUM_VIEWS, dims.rgb_dim, generator=g) * vis_real[..., None, None],
            DEPTH_FEATS: torch.rand(B, Nv, NUM_VIEWS, dims.depth_dim, generator=g) * vis_real[..., None, None],
            VIEW_CAND: view_cand,
            NODE_UID: (torch.arange(B * Nv).view(B, Nv) + 1) * vis_real,
            GHOST_OBS: ghost_obs,
            POS_FTS: pos_fts,
            PAIR_DIST: pair,
            STEP_IDS: step_ids,
            NODE_MASK: node_mask,
            ACTION_MASK: action_mask,
            EXPERT_ACTION: expert,
            EPISODE_ID: torch.arange(B),
            GROUP_ID: torch.arange(B),
        },
        batch_size=[B],
    )
