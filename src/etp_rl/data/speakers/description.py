"""A plain, simulator-free description of a path, the input of the house-world speakers.

``sim/house/describe.py`` builds it from a house and a path (data/ sits below sim/, so the speakers never see
the simulator). Everything in it is true of the world: the rooms the path passes through, the turn at each
room change, the doors crossed, and only landmarks that are visible in the agent's views along the path.
It also carries the per-viewpoint form (``ViewpointTruth`` + relative turn to the next viewpoint) that the
annotation pipeline and the RxR-like / hallucinating speakers read.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..annotate.records import ViewpointTruth
from ..turns import turn_class

__all__ = ["LandmarkMention", "PathDescription", "PathSegment", "turn_class"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class LandmarkMention:
    """A visible object: ``category`` (catalog name, e.g. ``"couch"``), named ``colour`` (None for windows,
    mirrors), ``relation`` to the walker (``"left"``, ``"right"``, ``"front"``), distance and room type."""

    category: str
    colour: str | None
    relation: str
    distance_m: float
    room: str


@dataclass(frozen=True)
class PathSegment:
    """The part of the path inside one room.

    ``turn``: ``turn_class`` of the heading change on entering this room (segment 0: the start turn);
    ``through_door``: the room is entered through a door (not an open-plan opening); ``landmarks``: visible
    objects along the segment, most salient first; ``through_opening``: entered through an open-plan opening.
    """

    room: str
    turn: str
    turn_rad: float
    length_m: float
    through_door: bool
    landmarks: tuple[LandmarkMention, ...] = ()
    through_opening: bool = False


@dataclass(frozen=True)
class PathDescription:
    """What a speaker may say about a path. ``segments[0]`` is the start room; ``stop_landmark`` is a visible
    object next to the goal (None if there is none); ``viewpoints`` / ``rel_next`` / ``positions`` give the
    per-reference-viewpoint form (``len(rel_next) == len(viewpoints) - 1``)."""

    segments: tuple[PathSegment, ...]
    start_turn: str
    stop_landmark: LandmarkMention | None
    goal_room: str
    length_m: float
    viewpoints: tuple[ViewpointTruth, ...] = ()
    rel_next: tuple[float, ...] = ()
    positions: tuple[Vec3, ...] = ()

    @property
    def rooms(self) -> tuple[str, ...]:
        """Room types passed through, in order."""
        return tuple(s.room for s in self.segments)
