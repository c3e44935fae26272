"""Matterport3D navigation graphs (``mp3d/connectivity/<scan>_connectivity.json``) in Habitat coordinates.

Rules (docs/conventions.md §2.2, docs/data.md "Coordinate conventions"):

* a node is a viewpoint with ``included`` true (isolated included viewpoints are kept, with no edges);
* the camera centre is ``(pose[3], pose[7], pose[11])`` in MP3D (z up) and ``(x, z, -y)`` in Habitat (y up);
  the agent stands on the floor point, camera centre minus ``height`` along the up axis;
* an undirected edge i–j exists iff ``unobstructed`` is true and both ends are included; its length is the 3-D
  Euclidean distance between the camera centres (R2R's ``distance`` uses the same lengths);
* all-pairs shortest distances / hop counts / predecessors come from ``scipy.sparse.csgraph`` once per scan
  (scans are small: at most 348 nodes) and are cached.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from etp_rl.paths import data_root

__all__ = ["MissingDataError", "ScanGraph", "connectivity_dir", "list_scans", "load_scan_graph", "scene_split"]

logger = logging.getLogger(__name__)

CONNECTIVITY_SUBDIR = Path("mp3d") / "connectivity"


class MissingDataError(FileNotFoundError):
    """A real-data file is absent; the message says which and how to get it (``python -m etp_rl.data.verify``)."""


def connectivity_dir(root: str | Path | None = None) -> Path:
    """``<data root>/mp3d/connectivity``."""
    return Path(root if root is not None else data_root()) / CONNECTIVITY_SUBDIR


def _hint(root: Path) -> str:
    return f"(data root {root}; run `python -m etp_rl.data.verify --root {root}` to see what is missing and where it comes from)"


def list_scans(root: str | Path | None = None) -> list[str]:
    """The 90 scan ids of ``mp3d/connectivity/scans.txt``."""
    root = Path(root if root is not None else data_root())
    f = connectivity_dir(root) / "scans.txt"
    if not f.is_file():
        raise MissingDataError(f"missing scan list {f} {_hint(root)}")
    return [s.strip() for s in f.read_text().splitlines() if s.strip()]


def scene_split(split: str, root: str | Path | None = None) -> list[str]:
    """Scans of an R2R split: train and val_seen use ``scenes_train.txt``, val_unseen ``scenes_val.txt``,
    test ``scenes_test.txt`` (docs/conventions.md §2.4)."""
    name = {"train": "train", "val_seen": "train", "val_unseen": "val", "val": "val", "test": "test"}.get(split)
    if name is None:
        raise ValueError(f"unknown split {split!r}; expected train, val_seen, val_unseen or test")
    root = Path(root if root is not None else data_root())
    f = root / "mp3d" / f"scenes_{name}.txt"
    if not f.is_file():
        raise MissingDataError(f"missing scene list {f} {_hint(root)}")
    return [s.strip() for s in f.read_text().splitlines() if s.strip()]


@dataclass(frozen=True, eq=False)
class ScanGraph:
    """One building's navigation graph. V = number of included viewpoints, in file order.

    Attributes:
        scan: MP3D scan id.
        ids: viewpoint ids, [V].
        index: viewpoint id -> node index.
        cam_pos: [V,3] float64 camera centres, Habitat frame.
        floor_pos: [V,3] float64 floor points (camera centre minus ``height`` on y), Habitat frame: agent positions.
        adj: [V,V] bool navigable edges (symmetric, no self loops).
        edge_len: [V,V] float64 edge lengths in metres (0 where no edge).
        visible: [V,V] bool line of sight between included viewpoints (symmetric as in the file).
        dist: [V,V] float64 all-pairs shortest path lengths in metres, inf if unreachable.
        hops: [V,V] float64 all-pairs hop counts, inf if unreachable.
        pred: [V,V] int32 predecessor of j on the shortest path from i (-9999 if none), scipy convention.
    """

    scan: str
    ids: tuple[str, ...]
    index: dict[str, int]
    cam_pos: np.ndarray
    floor_pos: np.ndarray
    adj: np.ndarray
    edge_len: np.ndarray
    visible: np.ndarray
    dist: np.ndarray
    hops: np.ndarray
    pred: np.ndarray

    @property
    def num_nodes(self) -> int:
        return len(self.ids)

    @property
    def num_edges(self) -> int:
        return int(self.adj.sum()) // 2

    def node(self, viewpoint: str) -> int:
        """Node index of ``viewpoint``; KeyError naming the scan if it is not an included viewpoint."""
        try:
            return self.index[viewpoint]
        except KeyError:
            raise KeyError(f"viewpoint {viewpoint!r} is not an included viewpoint of scan {self.scan!r}") from None

    def path(self, a: int, b: int) -> list[int]:
        """Node indices of the shortest path a -> b (both included); [] if unreachable."""
        if not np.isfinite(self.dist[a, b]):
            return []
        out = [b]
        while out[-1] != a:
            out.append(int(self.pred[a, out[-1]]))
        return out[::-1]


def _parse(scan: str, entries: list[dict], src: Path) -> ScanGraph:
    try:
        inc = np.array([bool(e["included"]) for e in entries])
        pose = np.array([e["pose"] for e in entries], dtype=np.float64)
        height = np.array([float(e["height"]) for e in entries])
        unob = np.array([e["unobstructed"] for e in entries], dtype=bool)
        vis = np.array([e["visible"] for e in entries], dtype=bool)
        ids_all = [str(e["image_id"]) for e in entries]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{src}: malformed connectivity entry ({err!r})") from err
    n = len(entries)
    if pose.shape != (n, 16) or unob.shape != (n, n) or vis.shape != (n, n):
        raise ValueError(f"{src}: pose/unobstructed/visible shapes {pose.shape}/{unob.shape}/{vis.shape}, expected "
                         f"({n},16)/({n},{n})/({n},{n})")
    keep = np.flatnonzero(inc)
    t = pose[keep][:, [3, 7, 11]]  # MP3D camera centres, z up
    cam = np.stack([t[:, 0], t[:, 2], -t[:, 1]], 1)  # Habitat (x, z, -y)
    floor = cam.copy()
    floor[:, 1] -= height[keep]
    adj = unob[np.ix_(keep, keep)]
    np.fill_diagonal(adj, False)
    if (adj != adj.T).any():
        raise ValueError(f"{src}: 'unobstructed' is not symmetric")
    diff = cam[:, None] - cam[None]
    elen = np.linalg.norm(diff, axis=-1) * adj
    vis_k = vis[np.ix_(keep, keep)]
    np.fill_diagonal(vis_k, False)
    # scipy drops explicit zeros in csr; a 0.0002 m edge exists, so clamp to a tiny positive length
    w = csr_matrix(np.where(adj, np.maximum(elen, 1e-9), 0.0))
    dist, pred = shortest_path(w, method="D", directed=False, return_predecessors=True)
    hops = shortest_path(w, method="D", directed=False, unweighted=True)
    ids = tuple(ids_all[i] for i in keep)
    return ScanGraph(
        scan=scan, ids=ids, index={v: i for i, v in enumerate(ids)}, cam_pos=cam, floor_pos=floor, adj=adj,
        edge_len=elen, visible=vis_k, dist=dist, hops=hops, pred=pred.astype(np.int32),
    )


@cache
def _load_cached(scan: str, root: str) -> ScanGraph:
    f = connectivity_dir(root) / f"{scan}_connectivity.json"
    if not f.is_file():
        raise MissingDataError(f"no connectivity graph for scan {scan!r}: {f} is missing {_hint(Path(root))}")
    try:
        entries = json.loads(f.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{f}: not valid JSON ({err}); the file may be corrupt {_hint(Path(root))}") from err
    g = _parse(scan, entries, f)
    logger.debug("loaded %s: %d nodes, %d edges", scan, g.num_nodes, g.num_edges)
    return g


def load_scan_graph(scan: str, root: str | Path | None = None) -> ScanGraph:
    """Load (and cache) the graph of ``scan`` from ``<root>/mp3d/connectivity/<scan>_connectivity.json``.

    Raises ``MissingDataError`` naming the file if it is absent.

    >>> g = load_scan_graph("17DRP5sb8fy")  # doctest: +SKIP
    >>> g.num_nodes, g.dist.shape  # doctest: +SKIP
    (48, (48, 48))
    """
    return _load_cached(scan, str(Path(root if root is not None else data_root()).resolve()))
