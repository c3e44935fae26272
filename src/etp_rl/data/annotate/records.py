"""Records that flow through the annotation pipeline: ground truth, requests, responses, the client protocol."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Literal, Protocol, Sequence, runtime_checkable

import numpy as np

from .segmentation import SplitScheme

__all__ = [
    "Side",
    "Landmark",
    "ViewpointTruth",
    "AnnotationRequest",
    "AnnotationResponse",
    "AnnotatorClient",
    "request_key",
]

Side = Literal["left", "front", "right"]


@dataclass(frozen=True)
class Landmark:
    """An object visible in one of the three views of a composite (``colour`` may be None)."""

    name: str
    side: Side
    colour: str | None = None
    distance_m: float | None = None


@dataclass(frozen=True)
class ViewpointTruth:
    """What the world knows about one composite: the room the viewpoint is in and the visible landmarks.

    ``floor_change`` is +1/-1 when the move *leaving* this viewpoint goes up/down stairs, 0 otherwise;
    ``through_door`` is True when that move passes a doorway.
    """

    room: str
    landmarks: tuple[Landmark, ...] = ()
    floor_change: int = 0
    through_door: bool = False


@dataclass(frozen=True)
class AnnotationRequest:
    """One trajectory to annotate in one model call.

    Attributes:
        key: cache key (:func:`request_key`): stable across runs for the same inputs.
        traj_id: the trajectory's id (as a string).
        prompt: the text of :func:`~etp_rl.data.annotate.prompt.build_prompt`.
        composites: ``[n, H, 3W, 3]`` uint8 composite images, one per viewpoint.
        schemes: the three split schemes the prompt lists.
        rel_next: ``[n-1]`` relative yaw (radians, + = left) of the red arrow at each viewpoint.
        truth: per-viewpoint ground truth (used by the offline annotator only; None for a pure VLM run).
    """

    key: str
    traj_id: str
    prompt: str
    composites: np.ndarray = field(repr=False)
    schemes: tuple[SplitScheme, ...]
    rel_next: tuple[float, ...]
    truth: tuple[ViewpointTruth, ...] | None = None


@dataclass(frozen=True)
class AnnotationResponse:
    """A model's raw answer (``text``) or why there is none (``error``); parsing happens in the pipeline."""

    key: str
    text: str | None
    error: str | None = None
    attempts: int = 1
    cached: bool = False


@runtime_checkable
class AnnotatorClient(Protocol):
    """Anything that answers annotation requests; ``model_id`` enters the cache key."""

    model_id: str

    def annotate(self, requests: Sequence[AnnotationRequest]) -> list[AnnotationResponse]:
        """Answer each request (same order); never raises for one bad request."""
        ...


def request_key(prompt: str, composites: np.ndarray, extra: str = "") -> str:
    """sha256 over the prompt, the composite pixels and ``extra`` (e.g. the attempt number)."""
    h = hashlib.sha256()
    h.update(prompt.encode())
    c = np.ascontiguousarray(composites)
    h.update(repr(c.shape).encode())
    h.update(c.tobytes())
    h.update(extra.encode())
    return h.hexdigest()
