"""VLN-CE episode metrics and the ETP-R1 RFT rewards, as pure batched torch functions.

Names follow habitat-lab's measures (``distance_to_goal``, ``success``, ``oracle_success``, ``spl``, ``ndtw``,
``sdtw``, ``path_length``, ``collisions``); the definitions are those of ``docs/conventions.md`` §4.2 (both
stacks) and §4.3 / ``docs/reference.md`` §8.2 (rewards). Unlike habitat's stateful per-env measures these take
whole padded episodes at once:

* ``path``   ``[B, T, 3]`` recorded agent positions (Habitat frame, start first), valid up to ``lengths [B]``;
* ``ref``    ``[B, R, 3]`` reference locations (the GT file's ``locations``), valid up to ``ref_lengths [B]``;
* ``dist_to_goal`` ``[B, T]`` geodesic distance of each recorded position to the goal, as the world computes it.
  Where a world gives none, :func:`euclidean_dist_to_goal` is the fallback (straight-line distance: it
  under-estimates the geodesic, so NE is smaller and SR/OSR larger than the benchmark's).

Padding values beyond the lengths are never read. Results are ``[B]`` tensors in ``path``'s floating dtype
(computed in float64). Two conventions are parameters (docs/conventions.md §7):

* success threshold comparison ``compare``: ``"le"`` (``d ≤ 3.0``, ETPNav/ETP-R1, the default since we reproduce
  ETP-R1) or ``"lt"`` (``d < 3.0``, Habitat, which also requires STOP: pass ``called_stop``);
* DTW ``dtw``: ``"fastdtw"`` (the default: fastdtw 0.3.4, radius 1, what the R2R-CE/RxR-CE leaderboards, VLN-CE
  (``NDTW.FDTW=True``) and ETP-R1 use, so published nDTW/SDTW are reproduced; its cost is ≥ the exact DTW cost)
  or ``"exact"`` (a batched vectorised DP, equal to ``dtw-python`` with the ``symmetric1`` step pattern).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Literal

import torch
from torch import Tensor

from etp_rl._fastdtw import fastdtw_cost_batch

__all__ = [
    "REWARD_SUCCESS_DISTANCE",
    "SUCCESS_DISTANCE",
    "aggregate",
    "collisions",
    "distance_to_goal",
    "dtw_distance",
    "episode_metrics",
    "euclidean_dist_to_goal",
    "gspl",
    "ndtw",
    "oracle_navigation_error",
    "oracle_success",
    "path_length",
    "r2r_reward",
    "remove_consecutive_duplicates",
    "rxr_reward",
    "sdtw",
    "spl",
    "success",
]

log = logging.getLogger(__name__)

SUCCESS_DISTANCE = 3.0  # m, evaluation success radius and nDTW threshold (docs/conventions.md §4.2)
REWARD_SUCCESS_DISTANCE = 1.5  # m, ETP-R1's GRPO reward success radius (reference quirk, docs/reference.md §8.2)
FORWARD_STEP_SIZE = 0.25  # m, one MOVE_FORWARD
MAX_DIST = 30.0  # m, the planner's distance scale (docs/conventions.md §5.2); replaces a non-finite distance in the rewards

DTWMethod = Literal["fastdtw", "exact"]
Compare = Literal["le", "lt"]


# ----------------------------------------------------------------------------------------------------------------
# helpers


def _check_lengths(lengths: Tensor, T: int, name: str = "lengths") -> Tensor:
    if lengths.ndim != 1 or lengths.dtype.is_floating_point:
        raise ValueError(f"{name} must be an integer tensor [B], got {tuple(lengths.shape)} {lengths.dtype}")
    if lengths.numel() and (int(lengths.min()) < 1 or int(lengths.max()) > T):
        raise ValueError(f"{name} must lie in [1, {T}] (padded size), got {lengths.tolist()[:8]}...")
    return lengths.long()


def _check_path(path: Tensor, lengths: Tensor, name: str = "path") -> Tensor:
    if path.ndim != 3 or path.shape[-1] != 3:
        raise ValueError(f"{name} must be [B, T, 3], got {tuple(path.shape)}")
    if lengths.shape[0] != path.shape[0]:
        raise ValueError(f"{name} has batch {path.shape[0]} but its lengths have {lengths.shape[0]}")
    return _check_lengths(lengths, path.shape[1], f"{name} lengths")


def _valid(lengths: Tensor, T: int) -> Tensor:
    """[B, T] True where t < lengths[b]."""
    return torch.arange(T, device=lengths.device) < lengths[:, None]


def _last(x: Tensor, lengths: Tensor) -> Tensor:
    """x[b, lengths[b] - 1] for x [B, T]."""
    return x.gather(1, (lengths.long() - 1).clamp_min(0)[:, None]).squeeze(1)


def _out_dtype(x: Tensor) -> torch.dtype:
    return x.dtype if x.dtype.is_floating_point else torch.get_default_dtype()


def _reached(d: Tensor, success_distance: float, compare: Compare) -> Tensor:
    if compare == "le":
        return d <= success_distance
    if compare == "lt":
        return d < success_distance
    raise ValueError(f"compare must be 'le' (ETP, d <= r) or 'lt' (Habitat, d < r), got {compare!r}")


# ----------------------------------------------------------------------------------------------------------------
# distance-based metrics


def euclidean_dist_to_goal(path: Tensor, goal: Tensor) -> Tensor:
    """Straight-line 3-D distance of every position to the goal: ``‖p_t − g‖₂``.

    The fallback for worlds without geodesic distances; it is a lower bound of the geodesic.

    Args:
        path: ``[B, T, 3]`` positions.
        goal: ``[B, 3]`` goal positions.

    Returns:
        ``[B, T]`` distances.
    """
    return torch.linalg.vector_norm(path - goal[:, None, :], dim=-1)


def path_length(path: Tensor, lengths: Tensor) -> Tensor:
    """Path length (PL / TL): ``PL = Σ_{t=1}^{T-1} ‖p_t − p_{t−1}‖₂``, 3-D Euclidean over the recorded path.

    Habitat's ``PathLength`` docstring says "geodesic" but sums Euclidean steps, as ETP does (docs/conventions.md §4.2); a
    teleport counts as one straight segment.

    Args:
        path: ``[B, T, 3]`` positions; lengths ``[B]`` valid counts (≥ 1).

    Returns:
        ``[B]`` metres.
    """
    lengths = _check_path(path, lengths)
    p = path.double()
    step = torch.linalg.vector_norm(p[:, 1:] - p[:, :-1], dim=-1)  # [B, T-1]
    step = torch.where(_valid(lengths - 1, path.shape[1] - 1), step, 0.0)
    return step.sum(1).to(_out_dtype(path))


def distance_to_goal(dist_to_goal: Tensor, lengths: Tensor) -> Tensor:
    """Navigation error NE (habitat ``distance_to_goal``): ``NE = d(p_T, G)``, the distance at the final position.

    Args:
        dist_to_goal: ``[B, T]`` distance of each recorded position to the goal (geodesic where the world gives
            it, else :func:`euclidean_dist_to_goal`).
        lengths: ``[B]``.

    Returns:
        ``[B]`` metres (``inf`` stays ``inf``: an unreachable goal).
    """
    lengths = _check_lengths(lengths, dist_to_goal.shape[1])
    return _last(dist_to_goal, lengths)


def oracle_navigation_error(dist_to_goal: Tensor, lengths: Tensor) -> Tensor:
    """Oracle navigation error (habitat ``oracle_navigation_error``): ``min_t d(p_t, G)``. Returns ``[B]``."""
    lengths = _check_lengths(lengths, dist_to_goal.shape[1])
    d = torch.where(_valid(lengths, dist_to_goal.shape[1]), dist_to_goal, math.inf)
    return d.min(1).values


def success(
    dist_to_goal: Tensor,
    lengths: Tensor,
    *,
    success_distance: float = SUCCESS_DISTANCE,
    compare: Compare = "le",
    called_stop: Tensor | None = None,
) -> Tensor:
    """Success rate SR (habitat ``success``): ``S = 1[d(p_T, G) ≤ r]`` (Anderson et al. 2018, arXiv:1807.06757).

    Args:
        dist_to_goal: ``[B, T]``; lengths ``[B]``.

    Keyword Args:
        success_distance: r, 3.0 m for evaluation (1.5 m in ETP-R1's rewards).
        compare: ``"le"`` (≤, ETPNav/ETP-R1, default) or ``"lt"`` (<, Habitat); they differ only at d = r exactly.
        called_stop: ``[B]`` bool; where given, success also requires STOP (Habitat: a time-out scores 0).

    Returns:
        ``[B]`` 0/1 floats.
    """
    s = _reached(distance_to_goal(dist_to_goal, lengths), success_distance, compare)
    if called_stop is not None:
        s = s & called_stop.bool()
    return s.to(_out_dtype(dist_to_goal))


def oracle_success(
    dist_to_goal: Tensor, lengths: Tensor, *, success_distance: float = SUCCESS_DISTANCE, compare: Compare = "le"
) -> Tensor:
    """Oracle success OSR (habitat ``oracle_success``): ``OS = 1[min_t d(p_t, G) ≤ r]``. Returns ``[B]`` 0/1."""
    s = _reached(oracle_navigation_error(dist_to_goal, lengths), success_distance, compare)
    return s.to(_out_dtype(dist_to_goal))


def spl(success: Tensor, shortest_path_length: Tensor, path_length: Tensor) -> Tensor:
    """Success weighted by path length: ``SPL = S · L / max(L, PL)`` (Anderson et al. 2018, arXiv:1807.06757).

    Args:
        success: ``[B]`` 0/1.
        shortest_path_length: ``[B]`` L: the geodesic start→goal, ``d(p_0, G)`` (= ``dist_to_goal[:, 0]``;
            Habitat recomputes it in-sim, it is *not* ``info.geodesic_distance``, docs/conventions.md §7, item 2).
        path_length: ``[B]`` PL from :func:`path_length`.

    Returns:
        ``[B]``; where ``max(L, PL) = 0`` (start on the goal, no motion) SPL = S.
    """
    L = shortest_path_length.double()
    den = torch.maximum(L, path_length.double())
    s = success.double()
    out = torch.where(den > 0, s * L / den.clamp_min(1e-12), s)
    out = torch.where(s > 0, out, 0.0)  # S = 0 → 0 even when L = inf
    return out.to(_out_dtype(success))


def gspl(
    success: Tensor,
    path_length: Tensor,
    forward_steps: Tensor,
    start_distance: Tensor,
    *,
    step_size: float = FORWARD_STEP_SIZE,
) -> Tensor:
    """SPL against the GT path length: ``gSPL = S · L_ref / max(L_ref, PL)``, ``L_ref = max(0.25·forward_steps, D₀)``.

    The SPL term of ETP-R1's RxR reward (docs/conventions.md §4.3, docs/reference.md §8.2; the reference code has no metric named
    gSPL). ``forward_steps`` comes from the GT file, ``D₀ = dist_to_goal[:, 0]``.

    Returns:
        ``[B]``.
    """
    L = torch.maximum(step_size * forward_steps.double(), start_distance.double())
    return spl(success, L, path_length)


def collisions(count: Tensor, lengths: Tensor, *, normalize: bool = False) -> Tensor:
    """Collision count (habitat ``collisions.count``) or rate (ETP: count / number of recorded positions).

    Args:
        count: ``[B]`` collided low-level steps, every one counted as Habitat's ``Collisions`` measure counts
            them (``PathRecorder.collisions``): blocked steps in a row count once each, at the start too.
        lengths: ``[B]`` recorded positions (the denominator of the rate).

    Keyword Args:
        normalize: False → count; True → count / lengths (ETPNav/ETP-R1, docs/conventions.md §4.2).

    Returns:
        ``[B]`` floats.
    """
    if count.dim() != 1 or count.shape != lengths.shape:
        raise ValueError(f"count must be [B] like lengths {tuple(lengths.shape)}, got {tuple(count.shape)}")
    if bool((count < 0).any()):
        raise ValueError("collision counts must be >= 0")
    n = count.to(torch.get_default_dtype())
    return n / lengths if normalize else n


# ----------------------------------------------------------------------------------------------------------------
# DTW


def remove_consecutive_duplicates(path: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
    """Drop positions equal (all coordinates, exactly) to the previous one, as VLN-CE's ``NDTW`` records them.

    Turns add no point to the DTW path (docs/conventions.md §4.2, §6.1). Batched: a stable sort moves kept points first.

    Args:
        path: ``[B, T, 3]``; lengths ``[B]``.

    Returns:
        ``(path [B, T, 3], lengths [B])``: kept points first, then the dropped points and padding (never read).
    """
    lengths = _check_path(path, lengths)
    T = path.shape[1]
    keep = torch.ones(path.shape[:2], dtype=torch.bool, device=path.device)
    keep[:, 1:] = (path[:, 1:] != path[:, :-1]).any(-1)
    keep &= _valid(lengths, T)
    order = torch.sort((~keep).to(torch.uint8), dim=1, stable=True).indices  # kept first, in order
    out = path.gather(1, order[..., None].expand(-1, -1, 3))
    return out, keep.sum(1)


def _exact_dtw(q: Tensor, lq: Tensor, r: Tensor, lr: Tensor, chunk: int = 256) -> Tensor:
    """Exact DTW cost [B] (float64): episodes sorted by length and run in chunks cropped to their own padding."""
    if q.shape[0] <= chunk:
        return _exact_dtw_block(q[:, : int(lq.max())], lq, r[:, : int(lr.max())], lr)
    order = torch.argsort(lq * (int(lr.max()) + 1) + lr)
    out = q.new_empty(q.shape[0], dtype=torch.float64)
    for idx in order.split(chunk):
        a, b = int(lq[idx].max()), int(lr[idx].max())
        out[idx] = _exact_dtw_block(q[idx, :a], lq[idx], r[idx, :b], lr[idx])
    return out


def _exact_dtw_block(q: Tensor, lq: Tensor, r: Tensor, lr: Tensor) -> Tensor:
    """Exact DTW cost, batched, float64. Steps (1,0), (0,1), (1,1), unit weights (dtw-python ``symmetric1``).

    Row recurrence D[i, j] = c[i, j] + min(m_j, D[i, j−1]) with m_j = min(D[i−1, j], D[i−1, j−1]) unrolls to
    D[i, j] = S_j + min_{k≤j}(m_k − S_{k−1}), S the row's prefix sums of c: one ``cummin`` per row, so the loop is
    over the shorter series only and vectorised over the batch and the other series; memory O(B·R).
    """
    if q.shape[1] > r.shape[1]:  # DTW is symmetric: loop over the shorter padded axis
        q, lq, r, lr = r, lr, q, lq
    q, r = q.double(), r.double()
    B, Tq, Tr = q.shape[0], q.shape[1], r.shape[1]
    inf = torch.full((B, 1), math.inf, dtype=q.dtype, device=q.device)
    m = torch.cat([q.new_zeros(B, 1), inf.expand(B, Tr - 1)], dim=1)  # row 0: virtual D[-1, -1] = 0
    out = q.new_zeros(B)
    last_q, last_r = (lq - 1)[:, None], (lr - 1)[:, None]
    for i in range(Tq):
        c = torch.linalg.vector_norm(r - q[:, i : i + 1], dim=-1)  # [B, Tr] exact Euclidean (no matmul trick)
        S = c.cumsum(1)
        D = S + torch.cummin(m - (S - c), dim=1).values  # S - c = S_{k-1}
        out = torch.where(last_q[:, 0] == i, D.gather(1, last_r)[:, 0], out)
        m = torch.minimum(D, torch.cat([inf, D[:, :-1]], dim=1))
    return out


def _fast_dtw(q: Tensor, lq: Tensor, r: Tensor, lr: Tensor, radius: int) -> Tensor:
    """FastDTW cost [B] (float64) of the padded batch: one numba call, equal to the fastdtw package per pair."""
    qn, rn = q.detach().double().cpu().numpy(), r.detach().double().cpu().numpy()
    out = fastdtw_cost_batch(qn, lq.detach().cpu().numpy(), rn, lr.detach().cpu().numpy(), radius)
    return torch.from_numpy(out).to(q.device)


def dtw_distance(
    path: Tensor,
    lengths: Tensor,
    ref: Tensor,
    ref_lengths: Tensor,
    *,
    dtw: DTWMethod = "fastdtw",
    radius: int = 1,
    dedup: bool = True,
) -> Tensor:
    """DTW cost ``min_W Σ_{(i,j)∈W} ‖q_i − r_j‖₂`` over monotone warpings from (1,1) to (|Q|,|R|) (docs/conventions.md §4.2).

    Args:
        path: ``[B, T, 3]`` predicted positions Q; lengths ``[B]``.
        ref: ``[B, R, 3]`` reference locations; ref_lengths ``[B]``.

    Keyword Args:
        dtw: ``"fastdtw"`` (default; radius-1 FastDTW as the leaderboard, cost ≥ exact) or ``"exact"``.
        radius: FastDTW radius (1 = leaderboard).
        dedup: drop consecutive duplicate predicted positions first (VLN-CE records positions that way).

    Returns:
        ``[B]`` float64 cost in metres.
    """
    lengths = _check_path(path, lengths)
    ref_lengths = _check_path(ref, ref_lengths, "ref")
    if dedup:
        path, lengths = remove_consecutive_duplicates(path, lengths)
    if dtw == "exact":
        return _exact_dtw(path, lengths, ref, ref_lengths)
    if dtw == "fastdtw":
        return _fast_dtw(path, lengths, ref, ref_lengths, radius)
    raise ValueError(f"dtw must be 'fastdtw' or 'exact', got {dtw!r}")


def ndtw(
    path: Tensor,
    lengths: Tensor,
    ref: Tensor,
    ref_lengths: Tensor,
    *,
    threshold: float = SUCCESS_DISTANCE,
    dtw: DTWMethod = "fastdtw",
    dedup: bool = True,
) -> Tensor:
    """Normalised DTW: ``nDTW = exp(−DTW(Q, R) / (|R| · d_th))`` (Ilharco et al. 2019, arXiv:1907.05446).

    ``|R|`` is the number of reference points (``ref_lengths``), ``d_th`` = 3.0 m. See :func:`dtw_distance`.

    Returns:
        ``[B]`` in (0, 1], in ``path``'s dtype.

    Examples:
        >>> import torch
        >>> q = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]])
        >>> r = torch.tensor([[[0.0, 0, 0], [2, 0, 0]]])
        >>> round(ndtw(q, torch.tensor([3]), r, torch.tensor([2])).item(), 4)  # exp(-1 / (2 · 3))
        0.8465
    """
    cost = dtw_distance(path, lengths, ref, ref_lengths, dtw=dtw, dedup=dedup)
    return torch.exp(-cost / (ref_lengths.double() * threshold)).to(_out_dtype(path))


def sdtw(success: Tensor, ndtw: Tensor) -> Tensor:
    """Success weighted by nDTW: ``SDTW = S · nDTW`` (Ilharco et al. 2019, arXiv:1907.05446). Returns ``[B]``."""
    return success * ndtw


# ----------------------------------------------------------------------------------------------------------------
# one call for envs / evaluation


def episode_metrics(
    path: Tensor,
    lengths: Tensor,
    *,
    dist_to_goal: Tensor | None = None,
    goal: Tensor | None = None,
    ref: Tensor | None = None,
    ref_lengths: Tensor | None = None,
    shortest_path_length: Tensor | None = None,
    forward_steps: Tensor | None = None,
    collision_count: Tensor | None = None,
    called_stop: Tensor | None = None,
    success_distance: float = SUCCESS_DISTANCE,
    compare: Compare = "le",
    ndtw_threshold: float = SUCCESS_DISTANCE,
    dtw: DTWMethod = "fastdtw",
) -> dict[str, Tensor]:
    """All evaluation metrics of a batch of finished episodes (docs/conventions.md §4.2), habitat names.

    Args:
        path: ``[B, T, 3]`` recorded positions; lengths ``[B]``.

    Keyword Args:
        dist_to_goal: ``[B, T]`` geodesic distances to the goal along the path (from the world). If ``None``,
            ``goal`` must be given and the Euclidean distance is used (lower bound, see the module docstring).
        goal: ``[B, 3]``, for the Euclidean fallback.
        ref, ref_lengths: ``[B, R, 3]``, ``[B]`` GT locations → ``ndtw``, ``sdtw``.
        shortest_path_length: ``[B]`` L for SPL; default ``dist_to_goal[:, 0]``.
        forward_steps: ``[B]`` GT forward steps → ``gspl``.
        collision_count: ``[B]`` collided steps (see :func:`collisions`) → ``collisions`` (count) and
            ``collision_rate`` (ETP: count / recorded positions).
        called_stop: ``[B]`` bool, Habitat's STOP requirement for success (omit for ETP).
        success_distance, compare: see :func:`success`. ndtw_threshold: d_th of :func:`ndtw` (3.0 m; Habitat
            uses its SUCCESS_DISTANCE for both). dtw: see :func:`dtw_distance`.

    Returns:
        ``distance_to_goal`` (NE), ``success`` (SR), ``oracle_success`` (OSR), ``oracle_navigation_error``,
        ``path_length`` (TL), ``spl`` and, where their inputs are given, ``ndtw``, ``sdtw``, ``gspl``,
        ``collisions``, ``collision_rate``; each ``[B]``.

    Examples:
        >>> import torch
        >>> path = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]])
        >>> m = episode_metrics(path, torch.tensor([4]), goal=torch.tensor([[5.0, 0, 0]]),
        ...                     ref=path, ref_lengths=torch.tensor([4]), dtw="exact")
        >>> {k: round(v.item(), 3) for k, v in m.items()}  # doctest: +NORMALIZE_WHITESPACE
        {'distance_to_goal': 2.0, 'success': 1.0, 'oracle_success': 1.0, 'oracle_navigation_error': 2.0,
         'path_length': 3.0, 'spl': 1.0, 'ndtw': 1.0, 'sdtw': 1.0}
    """
    lengths = _check_path(path, lengths)
    if dist_to_goal is None:
        if goal is None:
            raise ValueError("episode_metrics needs dist_to_goal [B, T] (geodesic) or goal [B, 3] (Euclidean fallback)")
        dist_to_goal = euclidean_dist_to_goal(path, goal)
    if dist_to_goal.shape != path.shape[:2]:
        raise ValueError(f"dist_to_goal must be [B, T] = {tuple(path.shape[:2])}, got {tuple(dist_to_goal.shape)}")
    out: dict[str, Tensor] = {}
    out["distance_to_goal"] = distance_to_goal(dist_to_goal, lengths)
    s = success(dist_to_goal, lengths, success_distance=success_distance, compare=compare, called_stop=called_stop)
    out["success"] = s
    out["oracle_success"] = oracle_success(dist_to_goal, lengths, success_distance=success_distance, compare=compare)
    out["oracle_navigation_error"] = oracle_navigation_error(dist_to_goal, lengths)
    pl = path_length(path, lengths)
    out["path_length"] = pl
    d0 = dist_to_goal[:, 0]
    out["spl"] = spl(s, d0 if shortest_path_length is None else shortest_path_length, pl)
    if ref is not None:
        if ref_lengths is None:
            raise ValueError("ref given without ref_lengths")
        n = ndtw(path, lengths, ref, ref_lengths, threshold=ndtw_threshold, dtw=dtw)
        out["ndtw"] = n
        out["sdtw"] = sdtw(s, n)
    if forward_steps is not None:
        out["gspl"] = gspl(s, pl, forward_steps, d0)
    if collision_count is not None:
        out["collisions"] = collisions(collision_count, lengths)
        out["collision_rate"] = collisions(collision_count, lengths, normalize=True)
    return out


def aggregate(batches: Sequence[Mapping[str, Tensor]]) -> dict[str, float]:
    """Unweighted mean over all episodes of several :func:`episode_metrics` results (docs/conventions.md §4.4).

    Every dict must have the same keys. Non-finite values (an unreachable goal's NE) propagate into the mean.

    Returns:
        metric name → mean over every episode of every batch; also ``num_episodes``.
    """
    if not batches:
        raise ValueError("aggregate needs at least one batch of metrics")
    keys = list(batches[0])
    for i, b in enumerate(batches):
        if set(b) != set(keys):
            raise ValueError(f"batch {i} has keys {sorted(b)}, batch 0 has {sorted(keys)}")
    out = {k: float(torch.cat([b[k].reshape(-1).double().cpu() for b in batches]).mean()) for k in keys}
    out["num_episodes"] = float(sum(b[keys[0]].numel() for b in batches)) if keys else 0.0
    return out


# ----------------------------------------------------------------------------------------------------------------
# ETP-R1 RFT rewards (docs/reference.md §8.2)


def _distance_term(d: Tensor, dist_scale: float, dist_clip: tuple[float, float] | None) -> Tensor:
    r = 1.0 - d / dist_scale
    return r if dist_clip is None else r.clamp(dist_clip[0], dist_clip[1])


def _guard(d: Tensor, nonfinite_distance: float, what: str) -> tuple[Tensor, Tensor]:
    ok = torch.isfinite(d)
    if not bool(ok.all()):
        log.warning("%d non-finite %s replaced by %.1f m in the reward", int((~ok).sum()), what, nonfinite_distance)
    return torch.where(ok, d, nonfinite_distance), ok


def r2r_reward(
    path: Tensor,
    lengths: Tensor,
    dist_to_goal: Tensor,
    *,
    success_distance: float = REWARD_SUCCESS_DISTANCE,
    dist_scale: float = 6.0,
    dist_clip: tuple[float, float] | None = None,
    nonfinite_distance: float = MAX_DIST,
) -> Tensor:
    """ETP-R1's R2R trajectory reward: ``R = SPL + S + (1 − d/dist_scale)`` (docs/reference.md §8.2).

    ``d = D[-1]``, ``S = 1[d ≤ success_distance]``, ``SPL = S · D[0] / max(D[0], PL)``, PL Euclidean over the path.

    Args:
        path: ``[B, T, 3]``; lengths ``[B]``; dist_to_goal ``[B, T]`` geodesic D of each recorded position.

    Keyword Args:
        success_distance: 1.5 m = reference (``reward.success_dist``); 3.0 aligns it with evaluation.
        dist_scale: 6.0 = reference.
        dist_clip: ``None`` = reference (unclipped, negative beyond ``dist_scale``), or ``(lo, hi)``.
        nonfinite_distance: a non-finite distance (unreachable goal; reference gives −inf) is replaced by this
            (default 30 m, the planner's MAX_DIST) and that episode gets S = 0 and SPL = 0 (a fix, not an option).

    Returns:
        ``[B]`` rewards.
    """
    lengths = _check_path(path, lengths)
    d, ok = _guard(distance_to_goal(dist_to_goal, lengths).double(), nonfinite_distance, "final distances")
    d0, ok0 = _guard(dist_to_goal[:, 0].double(), nonfinite_distance, "start distances")
    s = (d <= success_distance) & ok
    pl = path_length(path, lengths).double()
    spl_ = torch.where(ok0, spl(s.double(), d0, pl), 0.0)
    r = spl_ + s.double() + _distance_term(d, dist_scale, dist_clip)
    return r.to(_out_dtype(path))


def rxr_reward(
    path: Tensor,
    lengths: Tensor,
    dist_to_goal: Tensor,
    ref: Tensor,
    ref_lengths: Tensor,
    forward_steps: Tensor,
    *,
    success_distance: float = REWARD_SUCCESS_DISTANCE,
    dist_scale: float = 6.0,
    dist_clip: tuple[float, float] | None = None,
    ndtw_threshold: float = SUCCESS_DISTANCE,
    dtw: DTWMethod = "fastdtw",
    nonfinite_distance: float = MAX_DIST,
) -> Tensor:
    """ETP-R1's RxR trajectory reward: ``R = nDTW + SDTW + (1 − d/dist_scale) + SPL_gt`` (docs/reference.md §8.2).

    ``nDTW = exp(−fastDTW(P, GT) / (|GT| · 3.0))`` against the GT ``locations``, ``SDTW = S · nDTW`` with S at
    ``success_distance`` (1.5 m), ``SPL_gt`` = :func:`gspl` (``L_ref = max(0.25·forward_steps, D[0])``).

    Args:
        path, lengths, dist_to_goal: as in :func:`r2r_reward`.
        ref: ``[B, R, 3]`` GT locations; ref_lengths ``[B]``; forward_steps ``[B]`` from the GT file.

    Keyword Args:
        success_distance, dist_scale, dist_clip, nonfinite_distance: as in :func:`r2r_reward`.
        ndtw_threshold: 3.0 m (reference). dtw: ``"fastdtw"`` = reference.

    Returns:
        ``[B]`` rewards.
    """
    lengths = _check_path(path, lengths)
    d, ok = _guard(distance_to_goal(dist_to_goal, lengths).double(), nonfinite_distance, "final distances")
    d0, ok0 = _guard(dist_to_goal[:, 0].double(), nonfinite_distance, "start distances")
    s = ((d <= success_distance) & ok).double()
    pl = path_length(path, lengths).double()
    n = ndtw(path, lengths, ref, ref_lengths, threshold=ndtw_threshold, dtw=dtw).double()
    g = torch.where(ok0, gspl(s, pl, forward_steps, d0), 0.0)
    r = n + s * n + _distance_term(d, dist_scale, dist_clip) + g
    return r.to(_out_dtype(path))
