"""Metrics and RFT rewards: hand-computed answers, invariants, batching, and the real val_unseen GT paths."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
import torch
from dtw import dtw as dtw_python

import etp_rl.metrics
from etp_rl.data import R2R_CE_DIRNAME, load_split
from etp_rl.metrics import (
    aggregate,
    collisions,
    distance_to_goal,
    dtw_distance,
    episode_metrics,
    euclidean_dist_to_goal,
    gspl,
    ndtw,
    oracle_navigation_error,
    oracle_success,
    path_length,
    r2r_reward,
    remove_consecutive_duplicates,
    rxr_reward,
    sdtw,
    spl,
    success,
)
from etp_rl.paths import data_root


def T(x, dtype=torch.float64) -> torch.Tensor:
    return torch.tensor(x, dtype=dtype)


def L(*n: int) -> torch.Tensor:
    return torch.tensor(n, dtype=torch.long)


def line(xs, pad_to: int | None = None) -> torch.Tensor:
    """[1, T, 3] points (x, 0, 0), padded with garbage (NaN) that must never be read."""
    pts = [[float(x), 0.0, 0.0] for x in xs]
    if pad_to:
        pts += [[math.nan] * 3] * (pad_to - len(pts))
    return T([pts])


# ---------------------------------------------------------------------------------------------------------------
# hand-computed answers


def test_path_length_known_and_ignores_padding() -> None:
    p = T([[[0, 0, 0], [3, 4, 0], [3, 4, 12], [math.nan] * 3], [[1, 1, 1]] * 4])
    assert path_length(p, L(3, 1)).tolist() == [5.0 + 12.0, 0.0]
    assert path_length(p.float(), L(3, 1)).dtype == torch.float32


def test_ne_sr_osr_known() -> None:
    d = T([[6.0, 2.0, 4.0, 3.0], [5.0, 3.0, 9.0, 9.0], [1.0, 1.0, 1.0, 1.0]])
    lengths = L(4, 2, 1)
    assert distance_to_goal(d, lengths).tolist() == [3.0, 3.0, 1.0]
    assert oracle_navigation_error(d, lengths).tolist() == [2.0, 3.0, 1.0]
    # d = 3.0 exactly: ETP (≤) succeeds, Habitat (<) fails
    assert success(d, lengths).tolist() == [1.0, 1.0, 1.0]
    assert success(d, lengths, compare="lt").tolist() == [0.0, 0.0, 1.0]
    assert success(d, lengths, compare="lt", called_stop=torch.tensor([True, True, False])).tolist() == [0, 0, 0]
    assert success(d, lengths, success_distance=1.5).tolist() == [0.0, 0.0, 1.0]
    assert oracle_success(d, L(4, 1, 1), success_distance=2.5).tolist() == [1.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="'le'"):
        success(d, lengths, compare="leq")  # type: ignore[arg-type]


def test_spl_known() -> None:
    s, Lstar, pl = T([1.0, 1.0, 0.0, 1.0, 1.0]), T([4.0, 4.0, 4.0, 0.0, 5.0]), T([5.0, 2.0, 5.0, 0.0, 5.0])
    assert spl(s, Lstar, pl).tolist() == [0.8, 1.0, 0.0, 1.0, 1.0]


def test_gspl_known() -> None:
    s, pl = T([1.0, 1.0, 0.0]), T([10.0, 10.0, 1.0])
    fs, d0 = L(20, 8, 20), T([4.0, 4.0, 4.0])
    # L_ref = max(0.25·fs, D0): 5 → 5/10; 2 < 4 → 4/10; failure → 0
    assert gspl(s, pl, fs, d0).tolist() == [0.5, 0.4, 0.0]


def test_dtw_ndtw_sdtw_known() -> None:
    q, r = line([0, 1, 2]), line([0, 2])
    # cost matrix |q_i - r_j| = [[0,2],[1,1],[2,0]]; best warping (0,0),(1,1),(2,1) → 0+1+0 = 1
    for method in ("exact", "fastdtw"):
        assert dtw_distance(q, L(3), r, L(2), dtw=method).item() == pytest.approx(1.0)
        assert ndtw(q, L(3), r, L(2), dtw=method).item() == pytest.approx(math.exp(-1 / (2 * 3.0)))
    n = ndtw(q, L(3), r, L(2), threshold=1.0)
    assert n.item() == pytest.approx(math.exp(-0.5))
    assert sdtw(T([0.0, 1.0]), T([0.7, 0.7])).tolist() == [0.0, 0.7]
    # a single point against [0, 2]: 0 + 2 = 2
    assert dtw_distance(line([0]), L(1), r, L(2), dtw="exact").item() == pytest.approx(2.0)


def test_consecutive_duplicates_removed() -> None:
    q = line([0, 0, 1, 1, 1, 2, 0], pad_to=9)
    out, n = remove_consecutive_duplicates(q, L(7))
    assert n.tolist() == [4] and out[0, :4, 0].tolist() == [0.0, 1.0, 2.0, 0.0]
    r = line([0, 2])
    qd = line([0, 0, 1, 1, 2], pad_to=6)
    # deduped [0,1,2] → 1; raw: the repeated 1 costs 1 more
    assert dtw_distance(qd, L(5), r, L(2), dtw="exact").item() == pytest.approx(1.0)
    assert dtw_distance(qd, L(5), r, L(2), dtw="exact", dedup=False).item() == pytest.approx(2.0)


def test_collisions_known() -> None:
    # every collided step counts; the rate divides by the recorded positions (ETP)
    assert collisions(L(2, 3), L(4, 2)).tolist() == [2.0, 3.0]
    assert collisions(L(2, 3), L(4, 2), normalize=True).tolist() == [0.5, 1.5]
    with pytest.raises(ValueError, match=r"\[B\]"):
        collisions(torch.zeros(2, 4, dtype=torch.long), L(4, 2))


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match=r"\[B, T, 3\]"):
        path_length(torch.zeros(2, 3), L(1, 1))
    with pytest.raises(ValueError, match="lie in"):
        path_length(torch.zeros(1, 3, 3), L(4))
    with pytest.raises(ValueError, match="integer"):
        path_length(torch.zeros(1, 3, 3), T([2.0]))
    with pytest.raises(ValueError, match="dtw must be"):
        dtw_distance(line([0, 1]), L(2), line([0]), L(1), dtw="slow")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dist_to_goal"):
        episode_metrics(line([0, 1]), L(2))


def test_episode_metrics_known_and_euclidean_fallback() -> None:
    p = line([0, 1, 2, 3, 4])
    goal = T([[5.0, 0.0, 0.0]])
    d = euclidean_dist_to_goal(p, goal)
    assert d.tolist() == [[5.0, 4.0, 3.0, 2.0, 1.0]]
    m = episode_metrics(p, L(5), goal=goal, ref=line([0, 5]), ref_lengths=L(2), forward_steps=L(24),
                        collision_count=L(1), dtw="exact")
    assert m["distance_to_goal"].item() == 1.0 and m["success"].item() == 1.0 and m["path_length"].item() == 4.0
    assert m["spl"].item() == 1.0  # L* = D0 = 5 ≥ PL = 4
    assert m["gspl"].item() == 1.0  # L_ref = max(6, 5) = 6 ≥ 4
    # DTW of [0..4] vs [0,5]: q_0..q_2 matched to 0 (0+1+2), q_3, q_4 to 5 (2+1) → 6
    assert m["ndtw"].item() == pytest.approx(math.exp(-6 / 6.0))
    assert m["sdtw"].item() == pytest.approx(m["ndtw"].item())
    assert m["collisions"].item() == 1.0 and m["collision_rate"].item() == pytest.approx(0.2)
    m2 = episode_metrics(p, L(5), dist_to_goal=d, ref=line([0, 5]), ref_lengths=L(2), forward_steps=L(24),
                         collision_count=L(1), dtw="exact")
    assert {k: v.item() for k, v in m.items()} == {k: v.item() for k, v in m2.items()}


def test_aggregate_is_unweighted_episode_mean() -> None:
    a = {"success": T([1.0, 0.0]), "spl": T([0.5, 0.0])}
    b = {"success": T([1.0]), "spl": T([0.9])}
    out = aggregate([a, b])
    assert out["success"] == pytest.approx(2 / 3) and out["spl"] == pytest.approx(1.4 / 3)
    assert out["num_episodes"] == 3
    with pytest.raises(ValueError, match="keys"):
        aggregate([a, {"success": T([1.0])}])


def test_docstring_examples_run() -> None:
    res = doctest.testmod(etp_rl.metrics, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted >= 2 and res.failed == 0


# ---------------------------------------------------------------------------------------------------------------
# rewards (docs/reference.md §8.2)


def test_r2r_reward_known() -> None:
    p = torch.cat([line([0, 1, 2, 3, 4]), line([0, 1, 2, 3, 3])])
    d = T([[5.0, 4.0, 3.0, 2.0, 1.0], [5.0, 4.0, 3.0, 2.0, 2.0]])
    r = r2r_reward(p, L(5, 5), d)
    # ep 0: d=1 ≤ 1.5 → S=1, SPL = 5/max(5,4) = 1, R_d = 1 − 1/6;  ep 1: d=2 → S=0, SPL=0, R_d = 1 − 2/6
    assert r.tolist() == pytest.approx([2 + 5 / 6, 4 / 6])
    # success radius 3.0 turns ep 1 into a success (SPL = 5/max(5,3) = 1)
    assert r2r_reward(p, L(5, 5), d, success_distance=3.0)[1].item() == pytest.approx(2 + 4 / 6)


def test_reward_dist_clip_and_nonfinite_guard() -> None:
    p = line([0, 1])
    far = T([[13.0, 12.0]])
    assert r2r_reward(p, L(2), far).item() == pytest.approx(1 - 12 / 6)  # unclipped (reference)
    assert r2r_reward(p, L(2), far, dist_clip=(0.0, 1.0)).item() == 0.0
    inf = T([[5.0, math.inf]])
    r = r2r_reward(p, L(2), inf)
    assert torch.isfinite(r).all() and r.item() == pytest.approx(1 - 30 / 6)
    assert r2r_reward(p, L(2), inf, dist_clip=(-1.0, 1.0)).item() == -1.0
    nan0 = T([[math.nan, 1.0]])
    assert r2r_reward(p, L(2), nan0).item() == pytest.approx(1 + 5 / 6)  # S = 1, SPL guarded to 0


def test_rxr_reward_known() -> None:
    p = line([0, 1, 2, 3, 4])
    d = T([[5.0, 4.0, 3.0, 2.0, 1.0]])
    # path = GT → nDTW = 1, S = 1 (d=1 ≤ 1.5), SDTW = 1, R_d = 5/6, gSPL: L_ref = max(0.25·24, 5) = 6 → 6/max(6,4) = 1
    r = rxr_reward(p, L(5), d, line([0, 1, 2, 3, 4]), L(5), L(24))
    assert r.item() == pytest.approx(1 + 1 + 5 / 6 + 1)
    # a failure keeps only nDTW and R_d
    d2 = T([[5.0, 4.0, 3.0, 2.0, 2.0]])
    assert rxr_reward(p, L(5), d2, line([0, 1, 2, 3, 4]), L(5), L(24)).item() == pytest.approx(1 + 4 / 6)


# ---------------------------------------------------------------------------------------------------------------
# invariants on random paths


def _random_batch(seed: int, B: int = 12, Tm: int = 30, Rm: int = 20):
    g = torch.Generator().manual_seed(seed)
    p = torch.randn(B, Tm, 3, generator=g, dtype=torch.float64).cumsum(1)
    r = torch.randn(B, Rm, 3, generator=g, dtype=torch.float64).cumsum(1)
    lp = torch.randint(1, Tm + 1, (B,), generator=g)
    lr = torch.randint(1, Rm + 1, (B,), generator=g)
    p[:, 5] = p[:, 4]  # some consecutive duplicates
    return p, lp, r, lr


def test_exact_dtw_equals_dtw_python_and_fastdtw_is_an_upper_bound() -> None:
    p, lp, r, lr = _random_batch(0, B=16, Tm=40, Rm=25)
    # long wiggly paths make radius-1 FastDTW suboptimal on some episodes
    g = torch.Generator().manual_seed(1)
    p2 = torch.randn(8, 90, 3, generator=g, dtype=torch.float64) + torch.linspace(0, 10, 90)[:, None]
    r2 = torch.randn(8, 60, 3, generator=g, dtype=torch.float64) + torch.linspace(0, 10, 60)[:, None]
    for q, lq, rr, lrr in ((p, lp, r, lr), (p2, L(*[90] * 8), r2, L(*[60] * 8))):
        ex = dtw_distance(q, lq, rr, lrr, dtw="exact", dedup=False)
        ref = [
            dtw_python(q[b, : lq[b]].numpy(), rr[b, : lrr[b]].numpy(), dist_method="euclidean",
                       step_pattern="symmetric1").distance
            for b in range(q.shape[0])
        ]
        assert ex.tolist() == pytest.approx(ref, rel=1e-10)
        fa = dtw_distance(q, lq, rr, lrr, dtw="fastdtw", dedup=False)
        assert (fa >= ex - 1e-9).all()
    assert (fa > ex + 1e-6).any()  # the approximation really differs somewhere


def test_batching_equals_one_at_a_time() -> None:
    p, lp, r, lr = _random_batch(2)
    goal = p[torch.arange(p.shape[0]), lp - 1] + 1.0
    coll = torch.randint(0, 5, lp.shape, generator=torch.Generator().manual_seed(3))
    kw = {"ref": r, "ref_lengths": lr, "forward_steps": lr * 2, "collision_count": coll}
    for method in ("exact", "fastdtw"):
        batched = episode_metrics(p, lp, goal=goal, dtw=method, **kw)
        for b in range(p.shape[0]):
            n, m = int(lp[b]), int(lr[b])  # each episode alone, with its own (no) padding
            single = episode_metrics(p[b : b + 1, :n], lp[b : b + 1], goal=goal[b : b + 1], ref=r[b : b + 1, :m],
                                     ref_lengths=lr[b : b + 1], forward_steps=lr[b : b + 1] * 2,
                                     collision_count=coll[b : b + 1], dtw=method)
            for k, v in single.items():
                assert batched[k][b].item() == pytest.approx(v.item(), rel=1e-12, abs=1e-12), (k, b)
    rb = rxr_reward(p, lp, euclidean_dist_to_goal(p, goal), r, lr, lr * 2)
    r1 = torch.cat([rxr_reward(p[b : b + 1], lp[b : b + 1], euclidean_dist_to_goal(p[b : b + 1], goal[b : b + 1]),
                               r[b : b + 1], lr[b : b + 1], lr[b : b + 1] * 2) for b in range(p.shape[0])])
    assert rb.tolist() == pytest.approx(r1.tolist(), rel=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# real val_unseen reference paths

_CE = data_root() / "r2r_ce"


@pytest.fixture(scope="module")
def val_unseen():
    if not (_CE / R2R_CE_DIRNAME / "val_unseen").is_dir():
        pytest.skip(f"real data absent: need {_CE}/{R2R_CE_DIRNAME}/val_unseen (set $ETP_RL_DATA_ROOT)")
    ef = load_split(_CE, "val_unseen")
    eps = ef.episodes
    locs = [ef.gt[str(e.episode_id)].locations for e in eps]
    R = max(len(x) for x in locs)
    ref = torch.zeros(len(eps), R, 3, dtype=torch.float64)
    for i, x in enumerate(locs):
        ref[i, : len(x)] = torch.tensor(x, dtype=torch.float64)
        ref[i, len(x) :] = ref[i, len(x) - 1]
    lengths = torch.tensor([len(x) for x in locs])
    goal = torch.tensor([e.goals[0].position for e in eps], dtype=torch.float64)
    start = torch.tensor([e.start_position for e in eps], dtype=torch.float64)
    geo = torch.tensor([e.info["geodesic_distance"] for e in eps], dtype=torch.float64)
    fs = torch.tensor([ef.gt[str(e.episode_id)].forward_steps for e in eps])
    return ref, lengths, goal, start, geo, fs


@pytest.mark.data
def test_reference_path_against_itself(val_unseen) -> None:
    ref, lengths, goal, _, _, fs = val_unseen
    # every episode with exact DTW; FastDTW (pure Python) on every 10th episode
    m = episode_metrics(ref, lengths, goal=goal, ref=ref, ref_lengths=lengths, forward_steps=fs, dtw="exact")
    assert m["ndtw"].min().item() == 1.0 and m["success"].min().item() == 1.0 and m["sdtw"].min().item() == 1.0
    assert m["oracle_success"].min().item() == 1.0
    assert (m["distance_to_goal"] < 0.5).all()  # the follower stops within 0.5 m of the goal
    straight = torch.linalg.vector_norm(ref[torch.arange(len(lengths)), lengths - 1] - ref[:, 0], dim=-1)
    assert (m["path_length"] >= straight - 1e-9).all()  # triangle inequality
    sub = slice(0, None, 10)
    n = ndtw(ref[sub], lengths[sub], ref[sub], lengths[sub], dtw="fastdtw")
    assert n.min().item() == 1.0


@pytest.mark.data
def test_stopping_at_start_gives_the_geodesic(val_unseen) -> None:
    ref, lengths, _goal, start, geo, _ = val_unseen
    B = start.shape[0]
    path = start[:, None, :]
    m = episode_metrics(path, torch.ones(B, dtype=torch.long), dist_to_goal=geo[:, None], ref=ref,
                        ref_lengths=lengths, dtw="exact")
    assert torch.equal(m["distance_to_goal"], geo)
    assert torch.equal(m["success"], (geo <= 3.0).double()) and m["success"].sum().item() == 0  # all > 3 m
    assert torch.equal(m["oracle_success"], m["success"]) and (m["path_length"] == 0).all()
    assert torch.equal(m["spl"], m["success"])  # S · L / max(L, 0) = S
    # one point vs R reference points: DTW = Σ_j ‖s − r_j‖
    expected = torch.exp(-torch.linalg.vector_norm(ref - start[:, None], dim=-1).mul(
        torch.arange(ref.shape[1]) < lengths[:, None]).sum(1) / (lengths * 3.0))
    assert m["ndtw"].tolist() == pytest.approx(expected.tolist(), rel=1e-12)
    assert np.isclose(aggregate([m])["distance_to_goal"], geo.mean().item())


if __name__ == "__main__":
    pytest.main([__file__])
