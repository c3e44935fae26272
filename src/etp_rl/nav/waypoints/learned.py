"""Learned waypoint predictor: a small circular CNN over the 12 depth views → 120×12 navigability logits.

Trained (``python -m etp_rl.nav.train_waypoints``) with binary cross-entropy on the simulator's true straight-line
navigability (``HouseSim.navigable_heatmap``: bin a = 3a° clockwise, distance bin k = (k+1)·0.25 m). At
inference the predicted navigability gives a free range per angle (the distance of the first bin predicted
non-navigable), which is decoded exactly like the depth-geometric predictor (openness-weighted heatmap + NMS).

Input per view: the depth average-pooled to ``rows × cols`` (default 8 × 10, divided by the sensor range),
views re-ordered clockwise so that the 120 output bins follow the views.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from etp_rl.nav.waypoints.base import DIST_BIN_M, NUM_ANGLE_BINS, NUM_DIST_BINS, Candidates, bins_to_candidates
from etp_rl.nav.waypoints.depth_geometric import heatmap_from_free_range
from etp_rl.nav.waypoints.nms import nms_peaks, sample_in_sector
from etp_rl.perception.base import PanoramaViews
from etp_rl.sim.base import Simulator

__all__ = ["WaypointNet", "LearnedWaypointPredictor", "depth_input"]


def depth_input(depth: torch.Tensor, max_depth_m: float, rows: int = 8, cols: int = 10) -> torch.Tensor:
    """[K,12,1,H,W] depth → [K, rows, 12·cols] pooled, clockwise-ordered strip (column j = clockwise angle)."""
    k = depth.shape[0]
    d = F.adaptive_avg_pool2d((depth[:, :, 0] / max_depth_m).clamp(0, 1), (rows, cols))  # [K,12,rows,cols]
    cw = torch.remainder(-torch.arange(12), 12)  # clockwise order of the CCW views: 0, 11, 10, ...
    # view v covers clockwise angles 30·(12−v) ± 45°; its centre `cols` columns land on 10 bins each
    return d[:, cw].permute(0, 2, 1, 3).reshape(k, rows, 12 * cols)


class WaypointNet(nn.Module):
    """Circular 1-D CNN over the clockwise depth strip → logits [K,120,12]."""

    def __init__(self, rows: int = 8, cols: int = 10, hidden: int = 64) -> None:
        super().__init__()
        self.rows, self.cols, self.hidden = rows, cols, hidden
        self.net = nn.Sequential(
            nn.Conv1d(rows, hidden, 7, padding=3, padding_mode="circular"), nn.ReLU(),
            nn.Conv1d(hidden, hidden, 7, padding=3, padding_mode="circular"), nn.ReLU(),
            nn.Conv1d(hidden, hidden, 7, padding=3, padding_mode="circular"), nn.ReLU(),
            nn.Conv1d(hidden, NUM_DIST_BINS, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [K,rows,12·cols] → logits [K,120,12] (resampled to 120 angle bins)."""
        y = self.net(x)  # [K,12,12·cols]
        if y.shape[-1] != NUM_ANGLE_BINS:
            y = F.interpolate(y, size=NUM_ANGLE_BINS, mode="linear", align_corners=False)
        # output column j = angle bin j; the input columns of view i (its full 90° HFOV) sit at 10i..10i+9, so
        # the circular convolutions (receptive field ±9 columns) learn the per-view angular offsets
        return y.transpose(1, 2)


class LearnedWaypointPredictor:
    """Waypoints from a trained :class:`WaypointNet` (see module docstring)."""

    needs_views = True

    def __init__(self, net: WaypointNet, *, max_candidates: int = 5, clearance_m: float = 0.25,
                 threshold: float = 0.5, nms_angle_halfwidth: float = 8.0) -> None:
        self.net = net.eval()
        self.max_candidates, self.clearance_m, self.threshold = max_candidates, clearance_m, threshold
        self.nms_sigma = (7.0, nms_angle_halfwidth)

    @classmethod
    def load(cls, path: str | Path | None, *, world: str = "house_default", **kw) -> LearnedWaypointPredictor:
        """Weights from ``path``; ``None``: the house world's own, ``envs/<world>/waypoint_predictor.pt``."""
        if path is None:
            from etp_rl.paths import envs_root  # noqa: PLC0415

            path = envs_root() / world / "waypoint_predictor.pt"
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no learned waypoint checkpoint; train one with `python -m "
                                    f"etp_rl.nav.train_waypoints --world {world} --out {path}`, or name another "
                                    "world's with env.waypoints.checkpoint=...")
        ck = torch.load(path, map_location="cpu")
        net = WaypointNet(**ck["net_kwargs"])
        net.load_state_dict(ck["state_dict"])
        return cls(net, **kw)

    @torch.inference_mode()
    def navigability(self, sim: Simulator, views: PanoramaViews) -> torch.Tensor:
        """Predicted P(navigable) [K,120,12]."""
        x = depth_input(views.depth, sim.settings.depth_max_m, self.net.rows, self.net.cols)
        return torch.sigmoid(self.net(x))

    @torch.inference_mode()
    def __call__(self, sim: Simulator, idx: torch.Tensor, views: PanoramaViews | None, *, augment: bool = False,
                 generator: torch.Generator | None = None) -> Candidates:
        if views is None:
            raise ValueError("LearnedWaypointPredictor needs the rendered depth views")
        ok = (self.navigability(sim, views) > self.threshold).int().cumprod(-1)  # straight-line reachable prefix
        free = ok.sum(-1).float() * DIST_BIN_M + self.clearance_m  # [K,120] free range estimate
        free = torch.where(ok[..., -1].bool(), torch.full_like(free, 2 * NUM_DIST_BINS * DIST_BIN_M), free)
        logits = heatmap_from_free_range(free, clearance_m=self.clearance_m)
        a, d, m = nms_peaks(logits, self.max_candidates, self.nms_sigma)
        if augment:
            a, d = sample_in_sector(logits, a, m, generator)
        return bins_to_candidates(a, d, m)
