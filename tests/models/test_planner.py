"""ETPPlanner invariants: masking, padding invariance, determinism, batching, text cache, bf16."""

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
    PAIR_DIST,
    POS_FTS,
    RGB_FEATS,
    STEP_IDS,
    TASK_ID,
    VIEW_CAND,
    ObsDims,
)
from etp_rl.models import RFT_TRAINABLE, TEXT_EMBEDS, freeze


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


def test_text_cache_and_text_embeds_key_match_fresh_encoding():
    p = tiny_planner().eval()
    td = obs(4, seed=5)
    with torch.no_grad():
        ref = p(td)  # fills the cache
        # partial reset: two slots get a new instruction -> only those are re-encoded
        td2 = td.clone()
        other = obs(4, seed=6)
        for k in (INPUT_IDS, ATTENTION_MASK):
            td2[k][2:] = other[k][2:]
        rows = []
        h = p.text_encoder.register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
        cached = p(td2)
        p(td2)  # same instructions again: nothing re-encoded
        h.remove()
        assert rows == [2]  # only the two reset slots were encoded
        p.clear_text_cache()
        fresh = p(td2)
        text, _ = p.encode_text(td[INPUT_IDS], td[ATTENTION_MASK], td[("instruction", "task_id")])
        td3 = td.clone()
        td3[TEXT_EMBEDS] = text
        via_key = p(td3)
    fin = torch.isfinite(fresh)
    torch.testing.assert_close(cached[fin], fresh[fin], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(via_key[torch.isfinite(ref)], ref[torch.isfinite(ref)], atol=1e-5, rtol=1e-5)


def test_text_cache_invalidated_by_weight_update():
    p = tiny_planner().eval()
    td = obs(3, seed=10)
    with torch.no_grad():
        before = p(td)
        w = p.text_encoder.layers[0].ffn.output.weight
        w.add_(torch.randn(w.shape, generator=torch.Generator().manual_seed(0)))  # in place, like an optimizer
        after = p(td)
        p.clear_text_cache()
        fresh = p(td)
    fin = torch.isfinite(before)
    assert not torch.allclose(before[fin], after[fin])
    torch.testing.assert_close(after[fin], fresh[fin])


def test_text_dedup_encodes_once_per_instruction():
    p = tiny_planner().eval()
    td = obs(2, seed=7)
    traj = torch.stack([td[0]] * 3 + [td[1]] * 3)  # 2 trajectories x 3 steps
    calls = []
    h = p.text_encoder.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    p(traj)  # grad enabled: no cache, but one encoding per distinct instruction
    h.remove()
    assert calls == [2]


def test_bf16_autocast_close_to_fp32():
    p = tiny_planner().eval()
    td = obs(4, seed=8)
    with torch.no_grad():
        l32 = p(td)
        p.cfg.autocast_bf16 = True
        l16 = p(td)
        p.cfg.autocast_bf16 = False
    fin = torch.isfinite(l32)
    assert l16.dtype == torch.float32
    assert (l16[fin] - l32[fin]).abs().max() < 0.05


def test_bf16_autocast_training_gradients_close_to_fp32():
    """Autocast with grad (the fp32 attention core path of ``layers.sdpa``): logits and gradients ~ fp32."""
    p = tiny_planner().eval()
    td = obs(4, seed=8)
    grads, outs = {}, {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.autocast_bf16 = on
        outs[on] = p(td)
        fin = torch.isfinite(outs[on])
        outs[on][fin].logsumexp(0).backward()
        grads[on] = torch.cat([q.grad.flatten() for q in p.parameters() if q.grad is not None])
    p.cfg.autocast_bf16 = False
    fin = torch.isfinite(outs[False])
    assert (outs[True][fin] - outs[False][fin]).abs().max() < 0.05
    assert torch.nn.functional.cosine_similarity(grads[True], grads[False], dim=0) > 0.99


def test_bf16_inference_weight_copy():
    """bf16_inference: no-grad calls use a bf16 weight copy (cast once, refreshed per parameter on update); grad
    calls stay fp32."""
    p = tiny_planner().eval()
    td = obs(4, seed=8)
    with torch.no_grad():
        l32 = p(td)
        p.cfg.bf16_inference = True
        l16 = p(td)
        w = p.bf16_weights()
        assert p(td).equal(l16)
        assert all(p.bf16_weights()[n] is t for n, t in w.items())  # cached copy reused, tensor for tensor
    fin = torch.isfinite(l32)
    assert l16.dtype == torch.float32 and not l16.equal(l32)
    assert (l16[fin] - l32[fin]).abs().max() < 0.05
    assert all(v.dtype == torch.bfloat16 for v in w.values())
    torch.testing.assert_close(p(td)[fin], l32[fin], atol=1e-6, rtol=1e-6)  # grad enabled: the fp32 weights
    with torch.no_grad():
        p.sap_head.net[-1].bias.add_(1.0)  # an in-place update (optimizer step) refreshes that parameter only
        w2 = p.bf16_weights()
        changed = {n for n in w if w2[n] is not w[n]}
        assert changed == {f"sap_head.net.{len(p.sap_head.net) - 1}.bias"}, changed
        torch.testing.assert_close(p(td)[fin], l16[fin] + 1.0, atol=0.02, rtol=0)
    p.train()  # train mode (dropout in sampling) works on the bf16 path too
    with torch.no_grad():
        assert torch.isfinite(p(td)[fin]).all()


def _grads(p) -> dict[str, torch.Tensor]:
    return {n: q.grad.clone() for n, q in p.named_parameters() if q.grad is not None}


def test_bf16_training_gradients_reach_fp32_weights():
    """bf16_training: logits and fp32 gradients ~ the fp32 ones; frozen parts get none and are cast once."""
    p = tiny_planner().eval()
    td = obs(4, seed=8)
    fin = torch.isfinite(p(td).detach())
    runs = {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.bf16_training = on
        out = p(td)
        out[fin].logsumexp(0).backward()
        runs[on] = out.detach(), _grads(p)
    p.cfg.bf16_training = False
    (l32, g32), (l16, g16) = runs[False], runs[True]
    assert l16.dtype == torch.float32 and not l16.equal(l32)
    assert (l16[fin] - l32[fin]).abs().max() < 0.05
    assert g16.keys() == g32.keys() and all(g.dtype == torch.float32 for g in g16.values())
    flat = lambda g: torch.cat([v.flatten() for v in g.values()])
    assert torch.nn.functional.cosine_similarity(flat(g16), flat(g32), dim=0) > 0.99
    # RFT-style freeze: frozen parts get no gradient, their bf16 copy is cached across calls
    freeze(p, trainable=RFT_TRAINABLE)
    frozen = {n for n, q in p.named_parameters() if not q.requires_grad}
    p.cfg.bf16_training = True
    for rep in range(2):
        p.zero_grad(set_to_none=True)
        p(td)[fin].logsumexp(0).backward()
        cached = {n: t for n, t in p.bf16_weights().items() if n in frozen}
        if rep == 0:
            first = cached
    assert all(cached[n].data_ptr() == t.data_ptr() for n, t in first.items())  # not re-cast
    trainable = {n for n, q in p.named_parameters() if q.requires_grad}
    assert set(_grads(p)) <= trainable and not trainable & set(first)
    assert set(_grads(p)) == {n for n in g32 if n in trainable}


def test_bf16_training_casts_once_per_weight_update():
    """Two grad calls before a step (pretraining: SAP + MLM) share one cast; a step re-casts only what changed;
    the planner deep-copies with differentiable copies cached (the copy starts with an empty cache)."""
    import copy

    p = tiny_planner().eval()
    p.cfg.bf16_training = True
    td = obs(3, seed=4)
    opt = torch.optim.SGD(p.sap_head.parameters(), lr=0.1)
    ptrs = []
    for _ in range(2):
        sap = p(td).clamp_min(-1e4).sum()
        after_sap = {n: t.data_ptr() for n, (_, t) in p._bf16.items()}
        loss = sap + p.mlm_logits(td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID]).sum()
        ptrs.append({n: t.data_ptr() for n, (_, t) in p._bf16.items()})
        assert all(ptrs[-1][n] == v for n, v in after_sap.items())  # the MLM call reused the SAP call's casts
        loss.backward()
        opt.step()
        opt.zero_grad()
    p2 = copy.deepcopy(p)
    p.cfg.bf16_training = p2.cfg.bf16_training = False
    moved = {n for n in ptrs[0] if ptrs[0][n] != ptrs[1][n]}
    assert moved == {n for n, _ in p.sap_head.named_parameters(prefix="sap_head")}
    assert len(p2._bf16) == 0 and torch.equal(p2(td), p(td))


def test_bf16_training_with_text_embeds_leaves_text_encoder_alone():
    """Precomputed text embeddings: the trainable text encoder is not cast (its only used row, the panorama
    type embedding, is) and gets no gradient besides that row; logits match the path that encodes the text."""
    p = tiny_planner().eval()
    td = obs(4, seed=8)
    with torch.no_grad():
        text, _ = p.encode_text(td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID])
    td_te = td.clone()
    td_te[TEXT_EMBEDS] = text
    p.cfg.bf16_training = True
    via_key = p(td_te)
    fin = torch.isfinite(via_key)
    via_key[fin].sum().backward()
    p.cfg.bf16_training = False
    got = {n for n, q in p.named_parameters() if q.grad is not None and n.startswith("text_encoder.")}
    assert got == {"text_encoder.embeddings.token_type_embeddings.weight"}
    with torch.no_grad():
        p.cfg.bf16_inference = True
        ref = p(td)
    assert (via_key.detach()[fin] - ref[fin]).abs().max() < 0.05


def test_bf16_training_mlm_logits():
    """mlm_logits (pretraining) runs on the bf16 weight cast too, with fp32 gradients into the tied embeddings."""
    p = tiny_planner().eval()
    td = obs(3, seed=4)
    ids, am, task = td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID]
    outs = {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.bf16_training = on
        out = p.mlm_logits(ids, am, task, obs=td)
        out.logsumexp(-1).mean().backward()
        outs[on] = out.detach(), p.text_encoder.embeddings.word_embeddings.weight.grad.clone()
    p.cfg.bf16_training = False
    (a, ga), (b, gb) = outs[False], outs[True]
    assert b.dtype == torch.float32 and (a - b).abs().max() < 0.05
    assert gb.dtype == torch.float32
    assert torch.nn.functional.cosine_similarity(ga.flatten(), gb.flatten(), dim=0) > 0.99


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


@pytest.mark.parametrize("fused", [False, True])
def test_caches_follow_optimizer_steps(fused):
    """torch's fused AdamW does not bump ``_version`` by itself; the models package's step hook does, so the text
    cache and the bf16 weight copies see every optimizer step (a stale bf16 copy once stopped learning)."""
    p = tiny_planner().eval()
    td = obs(3, seed=4)
    opt = torch.optim.AdamW(p.parameters(), lr=1e-2, fused=fused)
    p.cfg.bf16_inference = True
    with torch.no_grad():
        before = p(td)  # fills the text cache and the bf16 copies
    p.cfg.bf16_inference = False
    p(td)[torch.isfinite(before)].sum().backward()
    v0 = p.sap_head.net[0].weight._version
    opt.step()
    assert p.sap_head.net[0].weight._version > v0
    p.cfg.bf16_inference = True
    with torch.no_grad():
        after = p(td)
        p.clear_text_cache()
        p._bf16.clear()
        fresh = p(td)
    assert torch.equal(after, fresh) and not torch.equal(after, before)


if __name__ == "__main__":
    pytest.main([__file__])
