"""ETPPlanner invariants: masking, padding invariance, determinism, batching, text dedup."""

from __future__ import annotations

import pytest
import torch
from _models_common import DIMS, obs, tiny_planner
from tensordict import TensorDict

from etp_rl.envs.contract import (
    ACTION_MASK,
    ATTENTION_MASK,
    DEPTH_FEATS,
    GHOST_OBS,
    INPUT_IDS,
    NODE_MASK,
    NODE_UID,
    PAIR_DIST,
    POS_FTS,
    RGB_FEATS,
    STEP_IDS,
    VIEW_CAND,
    ObsDims,
)


def _extend_and_permute(td: TensorDict, new: ObsDims, seed: int) -> tuple[TensorDict, torch.Tensor]:
    """Copy ``td`` into larger padded tensors with garbage in every padding slot, visited and ghost slots
    randomly permuted (real ones mixed with padding). Returns (new td, new_index [B,N_old] of each old node)."""
    g = torch.Generator().manual_seed(seed)
    B, Nv, Ng = td[RGB_FEATS].shape[0], td[RGB_FEATS].shape[1], td[GHOST_OBS].shape[1]
    L, Nv2, Ng2, M2 = td[INPUT_IDS].shape[1], new.max_visited, new.max_ghosts, new.max_ghost_obs
    N2 = 1 + Nv2 + Ng2
    vperm = torch.stack([torch.randperm(Nv2, generator=g)[:Nv] for _ in range(B)])  # old visited v -> new slot
    gperm = torch.stack([torch.randperm(Ng2, generator=g)[:Ng] for _ in range(B)])
    new_idx = torch.cat([torch.zeros(B, 1, dtype=torch.long), 1 + vperm, 1 + Nv2 + gperm], 1)  # [B,N]
    bi = torch.arange(B)[:, None]
    out = {}
    ids = torch.randint(1000, 30000, (B, new.max_text_len), generator=g)
    ids[:, :L] = torch.where(td[ATTENTION_MASK], td[INPUT_IDS], ids[:, :L])
    am = torch.zeros(B, new.max_text_len, dtype=torch.bool)
    am[:, :L] = td[ATTENTION_MASK]
    out[INPUT_IDS], out[ATTENTION_MASK] = ids, am
    for k, dim in ((RGB_FEATS, DIMS.rgb_dim), (DEPTH_FEATS, DIMS.depth_dim)):
        x = torch.randn(B, Nv2, 12, dim, generator=g)
        x[bi, vperm] = td[k]
        out[k] = x
    uid = torch.randint(1, 10**6, (B, Nv2), generator=g)  # garbage ids in the padding slots
    uid[bi, vperm] = td[NODE_UID]
    out[NODE_UID] = uid
    vc = torch.rand(B, Nv2, 12, generator=g) < 0.5
    vc[bi, vperm] = td[VIEW_CAND]
    out[VIEW_CAND] = vc
    go = torch.stack([torch.randint(0, Nv2, (B, Ng2, M2), generator=g), torch.randint(0, 12, (B, Ng2, M2),
                      generator=g)], -1)
    old = td[GHOST_OBS]
    remap = torch.where(old[..., 0] >= 0, vperm.gather(1, old[..., 0].clamp_min(0).view(B, -1)).view_as(old[..., 0]),
                        -1)
    o2 = torch.full((B, Ng, M2, 2), -1, dtype=torch.long)
    o2[:, :, : old.shape[2]] = torch.stack([remap, old[..., 1]], -1)
    go[bi, gperm] = o2
    out[GHOST_OBS] = go
    for k, shape, fill in ((POS_FTS, (B, N2, 7), None), (STEP_IDS, (B, N2), 7), (NODE_MASK, (B, N2), False),
                           (ACTION_MASK, (B, N2), False)):
        x = torch.randn(*shape, generator=g) if fill is None else torch.full(shape, fill, dtype=td[k].dtype)
        x[bi, new_idx] = td[k]
        out[k] = x
    pd = torch.rand(B, N2, N2, generator=g)
    pd[bi[:, :, None], new_idx[:, :, None], new_idx[:, None, :]] = td[PAIR_DIST]
    out[PAIR_DIST] = pd
    rest = {k: td[k] for k in td.keys(True, True) if k not in out}
    return TensorDict({**rest, **out}, batch_size=[B]), new_idx


def test_logits_shape_and_mask():
    p = tiny_planner().eval()
    td = obs(5)
    with torch.no_grad():
        logits = p(td)
    assert logits.shape == td[ACTION_MASK].shape
    assert torch.isneginf(logits[~td[ACTION_MASK]]).all()
    assert torch.isfinite(logits[td[ACTION_MASK]]).all()


def test_padding_extension_and_permutation_do_not_change_real_scores():
    p = tiny_planner().eval()
    td = obs(6, seed=1)
    big = ObsDims(max_text_len=64, max_visited=9, max_ghosts=13, max_ghost_obs=5, rgb_dim=DIMS.rgb_dim,
                  depth_dim=DIMS.depth_dim)
    td2, new_idx = _extend_and_permute(td, big, seed=2)
    with torch.no_grad():
        l1, l2 = p(td), p(td2)
    real = td[ACTION_MASK]
    moved = l2.gather(1, new_idx)
    torch.testing.assert_close(moved[real], l1[real], atol=1e-5, rtol=1e-5)
    assert torch.isneginf(l2[~td2[ACTION_MASK]]).all()


def test_batched_equals_per_sample_and_batch_dims():
    p = tiny_planner().eval()
    td = obs(4, seed=3)
    with torch.no_grad():
        full = p(td)
        single = torch.cat([p(td[i : i + 1]) for i in range(4)])
        bt = p(td.reshape(2, 2))  # [B,T] batches are flattened inside
    fin = torch.isfinite(full)
    torch.testing.assert_close(full[fin], single[fin], atol=1e-5, rtol=1e-5)
    assert bt.shape == (2, 2, full.shape[-1])
    torch.testing.assert_close(bt.reshape(4, -1)[fin], full[fin])


def test_eval_deterministic_train_stochastic():
    p = tiny_planner()
    td = obs(4, seed=4)
    p.eval()
    assert torch.equal(p(td), p(td))
    p.train()
    assert not torch.equal(p(td), p(td))  # dropout + task-embedding drop active in train mode


def test_text_dedup_encodes_once_per_instruction():
    p = tiny_planner().eval()
    td = obs(2, seed=7)
    traj = torch.stack([td[0]] * 3 + [td[1]] * 3)  # 2 trajectories x 3 steps
    calls = []
    h = p.text_encoder.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    p(traj)  # one encoding per distinct instruction
    h.remove()
    assert calls == [2]


def test_dpft_packed_equals_padded_layers():
    """DPFT on packed real rows == the padded layer computation on real rows (garbage in padding rows)."""
    p = tiny_planner().eval()
    g = torch.Generator().manual_seed(0)
    B, L, N, H = 3, 7, 5, p.cfg.hidden_size
    text, graph = torch.randn(B, L, H, generator=g), torch.randn(B, N, H, generator=g)
    tm = torch.arange(L)[None] < torch.tensor([7, 3, 5])[:, None]
    nm = torch.arange(N)[None] < torch.tensor([2, 5, 4])[:, None]
    pd = torch.rand(B, N, N, generator=g)
    from etp_rl.models.layers import additive_key_mask
    t_add = additive_key_mask(tm)
    with torch.no_grad():
        t_ref, g_ref = text, graph
        gm, gsm = p.dpft.graph_masks(nm, pd, torch.float32)
        for layer in p.dpft.layers:
            t_ref, g_ref = layer(t_ref, g_ref, t_add, gm, gsm)
        t_out, g_out = p.dpft(text, t_add, graph, nm, pd)
    torch.testing.assert_close(t_out[tm], t_ref[tm], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(g_out[nm], g_ref[nm], atol=1e-5, rtol=1e-5)
    assert (t_out[~tm] == 0).all() and (g_out[~nm] == 0).all()


def test_mlm_logits_shapes():
    p = tiny_planner().eval()
    td = obs(3, seed=9)
    pos = td[ATTENTION_MASK].clone()
    pos[:, 1:] = False
    out = p.mlm_logits(td[INPUT_IDS], td[ATTENTION_MASK], td[("instruction", "task_id")], td, positions=pos)
    assert out.shape == (3, p.cfg.vocab_size)
    # tied decoder: the word embedding gets gradient from the MLM loss
    out.logsumexp(-1).sum().backward()
    assert p.text_encoder.embeddings.word_embeddings.weight.grad.abs().sum() > 0


def test_bad_shapes_raise():
    p = tiny_planner().eval()
    td = obs(2)
    td[NODE_MASK] = td[NODE_MASK][:, :-1]
    td[ACTION_MASK] = td[ACTION_MASK][:, :-1]
    with pytest.raises(ValueError, match="node_mask"):
        p(td)


if __name__ == "__main__":
    pytest.main([__file__])
