"""View features for ``MP3DGraphSim``, which has no images: "blind" geometric descriptors and HDF5 feature files.

* :class:`BlindGraphFeaturizer` — per panorama view (12 views, 30° apart counter-clockwise, view 0 = agent
  heading; each view owns the ±15° sector around its centre) it describes what the graph says about that
  direction: navigable neighbours (count, nearest distance, elevation change — stairs), line-of-sight viewpoints
  (``visible``: a free-space proxy, how far one can see) and how open the space behind the neighbours is.
* :class:`HDF5ViewFeatures` — a user-supplied feature file, key ``{scan}_{viewpoint}`` → ``[36, D]`` (the MP3D
  discretisation: view i at elevation −30°/0°/+30° for rows i//12 = 0/1/2 and MP3D heading (i mod 12)·30°,
  clockwise; the layout of the standard precomputed CLIP features) or ``[12, D]`` (the middle row only). The
  agent's 12 views are picked from the absolute heading of each view (nearest 30° bin).
* :class:`GraphViewFeaturizer` — the ``ViewFeaturizer`` the env uses: ``rgb_feats`` from an HDF5 file (zeros
  of width ``rgb_dim`` when there is none: no image information) and ``depth_feats`` = blind descriptors.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from etp_rl.perception.base import PanoramaViews
from etp_rl.sim.base import Simulator
from etp_rl.sim.mp3d.graph_sim import MP3DGraphSim, yaw_to_target

__all__ = [
    "BLIND_DIM",
    "BLIND_FEATURE_NAMES",
    "BlindGraphFeaturizer",
    "FeatureFileError",
    "GraphViewFeaturizer",
    "HDF5ViewFeatures",
]

logger = logging.getLogger(__name__)

NV = 12
SECTOR = 2 * math.pi / NV
BLIND_FEATURE_NAMES = (
    "has_neighbour", "num_neighbours/2", "nearest_neighbour_dist/5", "nearest_neighbour_dy/2",
    "nearest_neighbour_elevation/(pi/2)", "nearest_neighbour_offset/15deg", "mean_neighbour_dy/2",
    "max_abs_neighbour_dy/2", "sum_neighbour_degree/10", "has_visible", "num_visible/5", "max_visible_dist/10",
    "mean_visible_dist/10", "min_visible_dy/2", "max_visible_dy/2", "node_degree/6",
)
BLIND_DIM = len(BLIND_FEATURE_NAMES)


def _require_graph_sim(sim: Simulator, who: str) -> MP3DGraphSim:
    if not isinstance(sim, MP3DGraphSim):
        raise TypeError(f"{who} reads the navigation graph and needs an MP3DGraphSim, got {type(sim).__name__}")
    return sim


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


class BlindGraphFeaturizer:
    """Geometric per-view descriptors [K,12,16] of agents' viewpoints (names in ``BLIND_FEATURE_NAMES``).

    Everything is computed relative to the agent's current yaw, so turning rotates the descriptors with the
    views. Vectorised over agents, neighbours and visible viewpoints (one-hot sector scatter).
    """

    dim = BLIND_DIM

    def __call__(self, sim: Simulator, idx: torch.Tensor) -> torch.Tensor:
        sim = _require_graph_sim(sim, "BlindGraphFeaturizer")
        pk = sim.packed
        idx = torch.as_tensor(idx, dtype=torch.long)
        scan, node, yaw = sim.scan_idx[idx], sim.nodes[idx], sim.yaws[idx]
        rows = pk.rows(scan, node)
        here = pk.floor[rows]  # [K,3]
        ar = torch.arange(NV)

        def sectors(others: torch.Tensor) -> tuple[torch.Tensor, ...]:
            m = others >= 0  # [K,M]
            pos = pk.floor[pk.rows(scan[:, None], others.clamp(min=0))]  # [K,M,3]
            d = pos - here[:, None]
            rel = torch.remainder(yaw_to_target(d) - yaw[:, None], 2 * math.pi)  # CCW from the heading
            view = torch.remainder(torch.round(rel / SECTOR).long(), NV)
            onehot = (view[..., None] == ar) & m[..., None]  # [K,M,12]
            dxz = torch.hypot(d[..., 0], d[..., 2])
            return onehot, dxz, d[..., 1], _wrap(rel - view * SECTOR), others.clamp(min=0)

        inf = float("inf")
        # navigable neighbours
        oh, dxz, dy, off, nb = sectors(pk.nbr[rows])
        ohf = oh.float()
        cnt = ohf.sum(1)  # [K,12]
        has = (cnt > 0).float()
        near_d, near_i = torch.where(oh, dxz[..., None], inf).min(1)  # [K,12]
        g = lambda t: t.gather(1, near_i) * has
        near_dy = g(dy)
        elev = torch.atan2(near_dy, near_d.clamp(min=1e-6).nan_to_num(posinf=1.0))
        mean_dy = (ohf * dy[..., None]).sum(1) / cnt.clamp(min=1)
        max_ady = torch.where(oh, dy.abs()[..., None], 0.0).amax(1)
        deg = pk.nbr_len[pk.rows(scan[:, None], nb)].float() * (pk.nbr[rows] >= 0)  # [K,M]
        sum_deg = (ohf * deg[..., None]).sum(1)
        # line-of-sight viewpoints
        vo, vd, vdy, _, _ = sectors(pk.vis[rows])
        vof = vo.float()
        vcnt = vof.sum(1)
        vhas = (vcnt > 0).float()
        vmax = torch.where(vo, vd[..., None], 0.0).amax(1)
        vmean = (vof * vd[..., None]).sum(1) / vcnt.clamp(min=1)
        vmin_dy = torch.where(vo, vdy[..., None], inf).amin(1).nan_to_num(posinf=0.0) * vhas
        vmax_dy = torch.where(vo, vdy[..., None], -inf).amax(1).nan_to_num(neginf=0.0) * vhas
        node_deg = pk.nbr_len[rows].float()[:, None].expand(-1, NV)
        feats = [
            has, cnt / 2, near_d.nan_to_num(posinf=0.0) * has / 5, near_dy / 2, elev * has / (math.pi / 2),
            g(off) / (SECTOR / 2), mean_dy / 2, max_ady / 2, sum_deg / 10, vhas, vcnt / 5, vmax / 10, vmean / 10,
            vmin_dy / 2, vmax_dy / 2, node_deg / 6,
        ]
        return torch.stack(feats, -1).float()  # [K,12,16]


class FeatureFileError(ValueError):
    """A view-feature HDF5 file that cannot be used; the message names the file and key."""


class HDF5ViewFeatures:
    """Reader of a per-viewpoint feature file: key ``{scan}_{viewpoint}`` → ``[36 or 12, D]`` float.

    Args:
        path: the HDF5 file.

    Keyword Args:
        dim: expected D (checked on open for every key; None = take it from the file).
        elevation: ``"middle"`` uses the 0° row of a 36-view file; ``"mean"`` averages the three rows.
        cache_size: number of viewpoints kept in memory (LRU).

    Raises ``FeatureFileError`` for an unreadable/corrupt file, inconsistent or unexpected shapes, and a
    ``KeyError`` naming scan, viewpoint and file for a missing key.
    """

    def __init__(self, path: str | Path, *, dim: int | None = None, elevation: Literal["middle", "mean"] = "middle",
                 cache_size: int = 4096) -> None:
        import h5py

        self.path = Path(path)
        if not self.path.is_file():
            raise FeatureFileError(f"view-feature file {self.path} does not exist")
        try:
            self._f = h5py.File(self.path, "r")
            shapes = {k: self._f[k].shape for k in self._f}
        except (OSError, KeyError, RuntimeError) as err:
            raise FeatureFileError(f"{self.path}: not a readable HDF5 file ({err}); it may be corrupt or truncated "
                                   "— re-create it with `python -m etp_rl.perception.extract_features`") from err
        if not shapes:
            raise FeatureFileError(f"{self.path}: holds no datasets")
        for k, s in shapes.items():
            if len(s) != 2 or s[0] not in (36, 12):
                raise FeatureFileError(f"{self.path}: key {k!r} has shape {s}; expected [36, D] or [12, D]")
        dims = {s[1] for s in shapes.values()}
        rows = {s[0] for s in shapes.values()}
        if len(dims) != 1 or len(rows) != 1:
            raise FeatureFileError(f"{self.path}: keys disagree on shape ({sorted(set(shapes.values()))[:4]})")
        self.dim = dims.pop()
        self.num_views = rows.pop()
        if dim is not None and dim != self.dim:
            raise FeatureFileError(f"{self.path}: feature dimension {self.dim}, but {dim} was expected "
                                   "(check the encoder / the model's rgb_dim)")
        self.keys = frozenset(shapes)
        self.elevation = elevation
        self.cache_size = cache_size
        self._cache: OrderedDict[str, torch.Tensor] = OrderedDict()

    def _row12(self, key: str) -> torch.Tensor:
        """[12, D] at MP3D headings 0, 30, ..., 330° clockwise (elevation row per ``self.elevation``)."""
        t = self._cache.get(key)
        if t is not None:
            self._cache.move_to_end(key)
            return t
        try:
            a = np.asarray(self._f[key][()], dtype=np.float32)
        except KeyError:
            scan, _, vp = key.partition("_")
            raise KeyError(f"{self.path}: no features for scan {scan!r} viewpoint {vp!r} (key {key!r})") from None
        except OSError as err:
            raise FeatureFileError(f"{self.path}: cannot read key {key!r} ({err}); the file may be corrupt") from err
        if self.num_views == 36:
            a = a.reshape(3, NV, -1)
            a = a[1] if self.elevation == "middle" else a.mean(0)
        t = torch.from_numpy(np.ascontiguousarray(a))
        self._cache[key] = t
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return t

    def views(self, scans: list[str], viewpoints: list[str], yaws: torch.Tensor) -> torch.Tensor:
        """[K,12,D] features of the agents' 12 views (view k at yaw + 30k° counter-clockwise)."""
        feats = torch.stack([self._row12(f"{s}_{v}") for s, v in zip(scans, viewpoints)])  # [K,12,D]
        k = torch.arange(NV, dtype=torch.float32)
        # absolute Habitat yaw of view k -> MP3D heading (2π − yaw), clockwise -> nearest heading bin
        heading = torch.remainder(2 * math.pi - (yaws[:, None] + k * SECTOR), 2 * math.pi)
        col = torch.remainder(torch.round(heading / SECTOR).long(), NV)  # [K,12]
        return feats.gather(1, col[..., None].expand(-1, -1, feats.shape[-1]))

    def close(self) -> None:
        self._f.close()


class GraphViewFeaturizer:
    """``ViewFeaturizer`` for ``MP3DGraphSim``: ``rgb_feats`` from an HDF5 file or zeros, ``depth_feats`` blind.

    Args:
        rgb_file: optional HDF5 view-feature file (see :class:`HDF5ViewFeatures`).

    Keyword Args:
        rgb_dim: width of the zero RGB features when there is no file (ignored otherwise).
        elevation: row choice for 36-view files.
    """

    needs_views = False

    def __init__(self, rgb_file: str | Path | None = None, *, rgb_dim: int = 8,
                 elevation: Literal["middle", "mean"] = "middle") -> None:
        self.blind = BlindGraphFeaturizer()
        self.rgb = HDF5ViewFeatures(rgb_file, elevation=elevation) if rgb_file else None
        self.rgb_dim = self.rgb.dim if self.rgb is not None else int(rgb_dim)
        self.depth_dim = BLIND_DIM

    @torch.inference_mode()
    def __call__(self, sim: Simulator, idx: torch.Tensor, views: PanoramaViews | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        sim = _require_graph_sim(sim, "GraphViewFeaturizer")
        idx = torch.as_tensor(idx, dtype=torch.long)
        depth = self.blind(sim, idx)
        if self.rgb is None:
            return torch.zeros(idx.numel(), NV, self.rgb_dim), depth
        sc, nd = sim.scan_idx[idx].tolist(), sim.nodes[idx].tolist()
        scans = [sim.scans[s] for s in sc]
        vps = [sim.packed.graphs[s].ids[n] for s, n in zip(sc, nd)]
        return self.rgb.views(scans, vps, sim.yaws[idx]), depth
