"""PrecisionPlanner: the text cache, bf16 autocast / bf16 weight copies, explicit invalidation; the planner
itself stays a plain module (no caches, no precision switches)."""

from __future__ import annotations

import copy

import pytest
import torch
from _models_common import obs, tiny_planner

from etp_rl.envs.contract import ATTENTION_MASK, INPUT_IDS, TASK_ID
from etp_rl.models import RFT_TRAINABLE, TEXT_EMBEDS, PlannerPolicy, PrecisionPlanner, freeze, make_actor, updated_by


def _fast(**kw) -> tuple:
    p = tiny_planner(**kw).eval()
    return p, PrecisionPlanner(p)


def test_text_cache_and_text_embeds_key_match_fresh_encoding():
    p, f = _fast()
    td = obs(4, seed=5)
    with torch.no_grad():
        ref = f(td)  # fills the cache
        # partial reset: two slots get a new instruction -> only those are re-encoded
        td2 = td.clone()
        other = obs(4, seed=6)
        for k in (INPUT_IDS, ATTENTION_MASK):
            td2[k][2:] = other[k][2:]
        rows = []
        h = p.text_encoder.register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
        cached = f(td2)
        f(td2)  # same instructions again: nothing re-encoded
        h.remove()
        assert rows == [2]  # only the two reset slots were encoded
        f.clear_text_cache()
        fresh = f(td2)
        text, _ = p.encode_text(td[INPUT_IDS], td[ATTENTION_MASK], td[("instruction", "task_id")])
        td3 = td.clone()
        td3[TEXT_EMBEDS] = text
        via_key = f(td3)
    fin = torch.isfinite(fresh)
    torch.testing.assert_close(cached[fin], fresh[fin], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(via_key[torch.isfinite(ref)], ref[torch.isfinite(ref)], atol=1e-5, rtol=1e-5)


def test_text_cache_held_until_invalidated():
    """The cache is explicit: an in-place weight change is seen only once ``invalidate`` names the weight (or
    names nothing, i.e. every weight); a change of another part keeps the cache."""
    p, f = _fast()
    td = obs(3, seed=10)
    rows = []
    p.text_encoder.register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
    with torch.no_grad():
        before = f(td)
        w = p.text_encoder.layers[0].ffn.output.weight
        w.add_(torch.randn(w.shape, generator=torch.Generator().manual_seed(0)))  # in place, like an optimizer
        stale = f(td)
        f.invalidate([p.sap_head.net[0].weight])  # not a text weight: the text cache stays
        assert f(td).equal(stale) and len(rows) == 1
        f.invalidate([w])
        after = f(td)
        f.invalidate()
        fresh = f(td)
    fin = torch.isfinite(before)
    assert stale.equal(before)
    assert not torch.allclose(before[fin], after[fin])
    torch.testing.assert_close(after[fin], fresh[fin])
    assert rows == [3, 3, 3]


@torch.no_grad()
def _logits_with(f: PrecisionPlanner, td, **switches) -> torch.Tensor:
    """No-grad logits with the given ``cfg`` switches on (off again afterwards)."""
    for k, v in switches.items():
        setattr(f.cfg, k, v)
    try:
        return f(td)
    finally:
        for k in switches:
            setattr(f.cfg, k, False)


def test_bf16_autocast_close_to_fp32():
    _, f = _fast()
    td = obs(4, seed=8)
    l32, l16 = _logits_with(f, td), _logits_with(f, td, autocast_bf16=True)
    fin = torch.isfinite(l32)
    assert l16.dtype == torch.float32
    assert (l16[fin] - l32[fin]).abs().max() < 0.05


def test_bf16_autocast_training_gradients_close_to_fp32():
    """Autocast with grad (the fp32 attention core path of ``layers.sdpa``): logits and gradients ~ fp32."""
    p, f = _fast()
    td = obs(4, seed=8)
    grads, outs = {}, {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.autocast_bf16 = on
        outs[on] = f(td)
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
    p, f = _fast()
    td = obs(4, seed=8)
    with torch.no_grad():
        l32 = f(td)
        p.cfg.bf16_inference = True
        l16 = f(td)
        w = f.bf16_weights()
        assert f(td).equal(l16)
        assert all(f.bf16_weights()[n] is t for n, t in w.items())  # cached copy reused, tensor for tensor
    fin = torch.isfinite(l32)
    assert l16.dtype == torch.float32 and not l16.equal(l32)
    assert (l16[fin] - l32[fin]).abs().max() < 0.05
    assert all(v.dtype == torch.bfloat16 for v in w.values())
    torch.testing.assert_close(f(td)[fin], l32[fin], atol=1e-6, rtol=1e-6)  # grad enabled: the fp32 weights
    with torch.no_grad():
        bias = p.sap_head.net[-1].bias
        bias.add_(1.0)  # an in-place update (optimizer step), announced: that parameter only is cast again
        f.invalidate([bias])
        w2 = f.bf16_weights()
        changed = {n for n in w if w2[n] is not w[n]}
        assert changed == {f"sap_head.net.{len(p.sap_head.net) - 1}.bias"}, changed
        torch.testing.assert_close(f(td)[fin], l16[fin] + 1.0, atol=0.02, rtol=0)
    p.train()  # train mode (dropout in sampling) works on the bf16 path too
    with torch.no_grad():
        assert torch.isfinite(f(td)[fin]).all()


def _grads(p) -> dict[str, torch.Tensor]:
    return {n: q.grad.clone() for n, q in p.named_parameters() if q.grad is not None}


def test_bf16_training_gradients_reach_fp32_weights():
    """bf16_training: logits and fp32 gradients ~ the fp32 ones; frozen parts get none and are cast once."""
    p, f = _fast()
    td = obs(4, seed=8)
    fin = torch.isfinite(f(td).detach())
    runs = {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.bf16_training = on
        out = f(td)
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
        f(td)[fin].logsumexp(0).backward()
        cached = {n: t for n, t in f.bf16_weights().items() if n in frozen}
        if rep == 0:
            first = cached
    assert all(cached[n].data_ptr() == t.data_ptr() for n, t in first.items())  # not re-cast
    trainable = {n for n, q in p.named_parameters() if q.requires_grad}
    assert set(_grads(p)) <= trainable and not trainable & set(first)
    assert set(_grads(p)) == {n for n in g32 if n in trainable}


def test_bf16_training_casts_once_per_weight_update():
    """Two grad calls before a step (pretraining: SAP + MLM) share one cast; a step re-casts only what changed;
    the wrapper deep-copies with differentiable copies cached (the copy starts with an empty cache)."""
    p, f = _fast()
    p.cfg.bf16_training = True
    td = obs(3, seed=4)
    opt = torch.optim.SGD(p.sap_head.parameters(), lr=0.1)
    ptrs = []
    for _ in range(2):
        sap = f(td).clamp_min(-1e4).sum()
        after_sap = {n: t.data_ptr() for n, (_, t) in f._bf16.items()}
        loss = sap + f.mlm_logits(td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID]).sum()
        ptrs.append({n: t.data_ptr() for n, (_, t) in f._bf16.items()})
        assert all(ptrs[-1][n] == v for n, v in after_sap.items())  # the MLM call reused the SAP call's casts
        loss.backward()
        opt.step()
        f.invalidate(updated_by(opt))
        opt.zero_grad()
    f2 = copy.deepcopy(f)
    p2 = f2.planner
    p.cfg.bf16_training = p2.cfg.bf16_training = False
    moved = {n for n in ptrs[0] if ptrs[0][n] != ptrs[1][n]}
    assert moved == {n for n, _ in p.sap_head.named_parameters(prefix="sap_head")}
    assert len(f2._bf16) == 0 and torch.equal(f2(td), f(td))


def test_bf16_training_with_text_embeds_leaves_text_encoder_alone():
    """Precomputed text embeddings: the trainable text encoder is not cast (its only used row, the panorama
    type embedding, is) and gets no gradient besides that row; logits match the path that encodes the text."""
    p, f = _fast()
    td = obs(4, seed=8)
    with torch.no_grad():
        text, _ = p.encode_text(td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID])
    td_te = td.clone()
    td_te[TEXT_EMBEDS] = text
    p.cfg.bf16_training = True
    via_key = f(td_te)
    fin = torch.isfinite(via_key)
    via_key[fin].sum().backward()
    p.cfg.bf16_training = False
    got = {n for n, q in p.named_parameters() if q.grad is not None and n.startswith("text_encoder.")}
    assert got == {"text_encoder.embeddings.token_type_embeddings.weight"}
    with torch.no_grad():
        p.cfg.bf16_inference = True
        ref = f(td)
    assert (via_key.detach()[fin] - ref[fin]).abs().max() < 0.05


def test_bf16_training_mlm_logits():
    """mlm_logits (pretraining) runs on the bf16 weight cast too, with fp32 gradients into the tied embeddings."""
    p, f = _fast()
    td = obs(3, seed=4)
    ids, am, task = td[INPUT_IDS], td[ATTENTION_MASK], td[TASK_ID]
    outs = {}
    for on in (False, True):
        p.zero_grad(set_to_none=True)
        p.cfg.bf16_training = on
        out = f.mlm_logits(ids, am, task, obs=td)
        out.logsumexp(-1).mean().backward()
        outs[on] = out.detach(), p.text_encoder.embeddings.word_embeddings.weight.grad.clone()
    p.cfg.bf16_training = False
    (a, ga), (b, gb) = outs[False], outs[True]
    assert b.dtype == torch.float32 and (a - b).abs().max() < 0.05
    assert gb.dtype == torch.float32
    assert torch.nn.functional.cosine_similarity(ga.flatten(), gb.flatten(), dim=0) > 0.99


@pytest.mark.parametrize("fused", [False, True])
def test_caches_follow_optimizer_steps(fused):
    """``invalidate(updated_by(opt))`` after a step (fused AdamW included, which does not bump ``_version``)
    refreshes the text cache and the bf16 copies of the stepped weights, and only those (a stale bf16 copy once
    stopped learning)."""
    p, f = _fast()
    td = obs(3, seed=4)
    opt = torch.optim.AdamW(p.parameters(), lr=1e-2, fused=fused)
    p.cfg.bf16_inference = True
    with torch.no_grad():
        before = f(td)  # fills the text cache and the bf16 copies
        w0 = f.bf16_weights()
    p.cfg.bf16_inference = False
    opt.zero_grad(set_to_none=True)
    f(td)[torch.isfinite(before)].sum().backward()  # the MLM head gets no gradient: not stepped
    opt.step()
    f.invalidate(updated_by(opt))
    p.cfg.bf16_inference = True
    with torch.no_grad():
        after = f(td)
        w1 = f.bf16_weights()
        f.invalidate()
        fresh = f(td)
    assert torch.equal(after, fresh) and not torch.equal(after, before)
    kept = {n for n in w0 if w1[n] is w0[n]}
    assert kept == {n for n, q in p.named_parameters() if q.grad is None} and kept
    assert all(n.startswith("mlm_head.") for n in kept)


def test_planner_has_no_precision_machinery():
    """The network ignores the precision switches and holds no cache: those are the wrapper's."""
    p = tiny_planner(bf16_inference=True, autocast_bf16=True).eval()
    ref = tiny_planner().eval()
    td = obs(3, seed=4)
    with torch.no_grad():
        assert p(td).equal(ref(td))
    assert not any(isinstance(v, dict) for k, v in vars(p).items() if not k.startswith("_"))
    assert {k for k in vars(p) if "cache" in k or "bf16" in k} == set()


def test_policy_keeps_the_planner_parameter_names():
    """A wrapped planner under the actor: same parameter names as the bare one (checkpoints and GRPO's functional
    parameters are unchanged), and the wrapper's calls are used."""
    p, f = _fast()
    bare, wrapped = make_actor(p), make_actor(f)
    assert list(bare.state_dict()) == list(wrapped.state_dict())
    calls = []
    f.forward = lambda td, _f=f.forward: calls.append(1) or _f(td)
    with torch.no_grad():
        wrapped(obs(2, seed=1))
    assert calls == [1]
    pol = next(m for m in copy.deepcopy(wrapped).modules() if isinstance(m, PlannerPolicy))
    assert pol.precision.planner is pol.planner and pol.planner is not p  # a copy keeps the two as one


if __name__ == "__main__":
    pytest.main([__file__])


def _rollout_steps(n_steps: int = 4, B: int = 3) -> list:
    """Observations of a growing graph: step t holds visited nodes 0..t, the node ids of earlier steps kept."""
    from etp_rl.envs.contract import NODE_MASK, NODE_UID

    base = obs(B, seed=21)
    steps = []
    for t in range(n_steps):
        td = base.clone()
        nm = td[NODE_MASK].clone()
        Nv = td[NODE_UID].shape[1]
        nm[:, 1:1 + Nv] = False
        nm[:, 1:2 + t] = True
        td[NODE_MASK] = nm
        td[NODE_UID] = (torch.arange(B * Nv).view(B, Nv) + 1) * nm[:, 1:1 + Nv]
        td["graph", "ghost_obs"] = td["graph", "ghost_obs"].clamp_max(t)  # ghosts seen from real nodes only
        steps.append(td)
    return steps


def test_pano_cache_encodes_each_node_once_and_matches_fresh():
    from etp_rl.envs.contract import NODE_UID

    p, f = _fast()
    rows = []
    p.pano_encoder.register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
    steps = _rollout_steps()
    with torch.no_grad():
        cached = [f(td) for td in steps]
        assert rows == [3, 3, 3, 3]  # B new panoramas per step, not B * (t + 1)
        rows.clear()
        fresh = [p(td.exclude(NODE_UID)) for td in steps]
        assert rows == [3, 6, 9, 12]
        # one call over a whole trajectory batch (an update): each distinct id once
        rows.clear()
        p(torch.cat(steps))
        assert rows == [12]
    for a, b in zip(cached, fresh):
        fin = torch.isfinite(b)
        torch.testing.assert_close(a[fin], b[fin], atol=1e-6, rtol=1e-6)


def test_pano_cache_off_in_train_mode_and_after_weight_change():
    """Dropout makes equal panoramas differ in train mode: no reuse there; a weight change is seen after
    ``invalidate`` names the weight."""
    from etp_rl.envs.contract import NODE_UID

    p, f = _fast()
    rows = []
    p.pano_encoder.register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
    a, b = _rollout_steps(2)
    with torch.no_grad():
        p.train()
        f(a), f(b)
        assert rows == [3, 6]  # train mode: every panorama, every call
        p.eval()
        rows.clear()
        f(a)
        w = p.pano_encoder.rgb_linear.weight
        w.add_(1.0)  # in place, like an optimizer step
        f.invalidate([w])
        after = f(b)
        assert rows == [3, 6]  # nothing reused after the change
        fresh = p(b.exclude(NODE_UID))
    fin = torch.isfinite(fresh)
    torch.testing.assert_close(after[fin], fresh[fin], atol=1e-6, rtol=1e-6)
