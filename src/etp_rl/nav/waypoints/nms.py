"""Heatmap decoding shared by every heatmap predictor: softmax, circular pad, greedy NMS, sector sampling.

Follows ETPNav's ``nms`` (docs/reference.md §2, docs/conventions.md §5.1): softmax over all 120×12 cells; up
to 5 greedy peaks; after each pick, zero the window |Δdistance| ≤ 7 bins (circular on the distance axis, the
reading of docs/reference.md §2) and |Δangle| ≤ 5 rows around the fractional row centre ``idx/12`` (true
division, a reference quirk). Deviation: the reference pads one angle row at each end and strips the pads
afterwards, which loses a peak picked on a pad row and wraps only one row; here the angle distance is exactly
circular, so no pad is needed. Cells with probability 0 (logit −inf) are never picked.
"""

from __future__ import annotations

import torch

from etp_rl.nav.waypoints.base import NUM_ANGLE_BINS, NUM_DIST_BINS

__all__ = ["nms_peaks", "sample_in_sector"]


def nms_peaks(
    logits: torch.Tensor, max_predictions: int = 5, sigma: tuple[float, float] = (7.0, 5.0)
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Greedy NMS on ``logits`` [K,120,12] -> (angle_bin [K,P], dist_bin [K,P], mask [K,P]), P = max_predictions.

    Peaks come out in decreasing probability. ``sigma = (distance half-width, angle half-width)`` in bins.
    """
    k, na, nd = logits.shape
    if (na, nd) != (NUM_ANGLE_BINS, NUM_DIST_BINS):
        raise ValueError(f"heatmap must be [K,{NUM_ANGLE_BINS},{NUM_DIST_BINS}], got {tuple(logits.shape)}")
    flat = torch.softmax(logits.flatten(1).float(), 1)  # [K,1440]
    rows = torch.arange(na, dtype=torch.float32, device=flat.device)[:, None].expand(na, nd).flatten()
    cols = torch.arange(nd, dtype=torch.float32, device=flat.device)[None, :].expand(na, nd).flatten()
    picks, ok = [], []
    for _ in range(max_predictions):  # loop over the <= 5 peaks, batched over K
        val, idx = flat.max(1)  # [K]
        good = val > 0
        picks.append(idx)
        ok.append(good)
        r0 = idx.float() / nd  # ref quirk (docs/reference.md §2): fractional row centre from true division
        c0 = (idx % nd).float()
        dr = (rows[None] - r0[:, None]).abs()
        dr = torch.minimum(dr, na - dr)  # circular angle axis (the reference pads one row each side)
        dc = (cols[None] - c0[:, None]).abs()
        dc = torch.minimum(dc, nd - dc)  # circular distance axis
        sup = (dr <= sigma[1]) & (dc <= sigma[0])
        flat = flat.masked_fill(sup & good[:, None], 0.0)
    idx = torch.stack(picks, 1)  # [K,P]
    mask = torch.stack(ok, 1)
    row = torch.div(idx, nd, rounding_mode="floor")
    return row * mask, (idx % nd) * mask, mask


def sample_in_sector(
    logits: torch.Tensor, angle_bin: torch.Tensor, mask: torch.Tensor, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Waypoint augmentation (docs/reference.md §2): for each peak, sample a cell from the softmax over its view's 30° sector.

    The sector of angle bin a is the 10 bins of view ⌊(a+5)/10⌋ (bins 10v−5 .. 10v+4, circular) × 12 distances.
    Returns (angle_bin [K,P], dist_bin [K,P]); padded entries are returned unchanged.
    """
    k, p = angle_bin.shape
    v = torch.div(angle_bin + 5, 10, rounding_mode="floor")  # clockwise sector id
    rows = torch.remainder(v[..., None] * 10 - 5 + torch.arange(10), NUM_ANGLE_BINS)  # [K,P,10]
    bi = torch.arange(k)[:, None, None].expand(k, p, 10)
    sec = logits[bi, rows]  # [K,P,10,12]
    flat = sec.flatten(2).float()
    flat = torch.where(torch.isfinite(flat).any(-1, keepdim=True), flat, torch.zeros_like(flat))
    probs = torch.softmax(flat, -1).view(k * p, -1)
    cell = torch.multinomial(probs, 1, generator=generator).view(k, p)
    a = torch.gather(rows, 2, torch.div(cell, NUM_DIST_BINS, rounding_mode="floor")[..., None]).squeeze(-1)
    d = cell % NUM_DIST_BINS
    return torch.where(mask, a, angle_bin), torch.where(mask, d, torch.zeros_like(d))
