"""RxR-like speaker: long, step-by-step descriptions of a route (RxR instructions average ~80-120 words).

Every move gets its own sentence: where the walker is, what is on each side, the turn, the distance walked,
the doorway or room entered, and what is seen on arrival; the goal is described with its surroundings.
It reads the same per-viewpoint facts as the offline annotator (room, left/front/right landmarks, the
relative direction to the next viewpoint), so everything it says is true.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..annotate.records import Landmark, ViewpointTruth
from ..turns import turn_class
from .description import PathDescription

__all__ = ["RxRLikeSpeaker"]

_NUM = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"]
_TURN = {
    "straight": ["Keep facing forward", "Stay facing the same way", "Continue straight ahead"],
    "slight_left": ["Turn slightly to your left", "Angle a little to the left"],
    "slight_right": ["Turn slightly to your right", "Angle a little to the right"],
    "left": ["Turn to your left", "Turn left", "Face to your left"],
    "right": ["Turn to your right", "Turn right", "Face to your right"],
    "sharp_left": ["Turn sharply to your left, almost all the way around",
                   "Turn around to your left until the wall is behind you"],
    "sharp_right": ["Turn sharply to your right, almost all the way around",
                    "Turn around to your right until the wall is behind you"],
}
_SIDE = {"left": "on your left", "right": "on your right", "front": "in front of you"}


def _lm(l: Landmark) -> str:
    return f"{l.colour} {l.name}" if l.colour else l.name


def _a(phrase: str) -> str:
    return ("an " if phrase[:1] in "aeiou" else "a ") + phrase


def _metres(d: float) -> str:
    n = int(round(d))
    return "less than a metre" if n < 1 else f"about {_NUM[min(n, 10)]} metre{'s' if n > 1 else ''}"


class RxRLikeSpeaker:
    """Long step-by-step instructions.

    Args:
        seed: seeds the wording choices (combined with the call's ``rng`` if given).

    Examples:
        >>> t = [ViewpointTruth("hallway"), ViewpointTruth("kitchen", (Landmark("sink", "front"),))]
        >>> s = RxRLikeSpeaker().speak_facts(t, [0.0], [[0, 0, 0], [0, 0, -2]])
        >>> "kitchen" in s and "sink" in s
        True
    """

    task_id = 2  # RxR-style (docs/architecture.md §4.7)

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)

    def speak(self, desc: PathDescription, rng: np.random.Generator | None = None) -> str:
        """One instruction for a path description (its per-viewpoint form), like ``ConciseSpeaker.speak``."""
        if not desc.viewpoints:
            raise ValueError("RxRLikeSpeaker needs PathDescription.viewpoints/rel_next/positions (per-viewpoint form)")
        return self.speak_facts(desc.viewpoints, desc.rel_next, np.asarray(desc.positions), rng)

    def speak_facts(
        self,
        truth: Sequence[ViewpointTruth],
        rel_next: Sequence[float],
        positions: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> str:
        """One instruction for the route ``truth[0] -> ... -> truth[-1]``; ``rel_next`` [n-1] radians (+ = left)."""
        n = len(truth)
        if len(rel_next) != n - 1 or len(positions) != n:
            raise ValueError(f"RxRLikeSpeaker: {n} viewpoints need {n - 1} turns and {n} positions, got "
                             f"{len(rel_next)} and {len(positions)}")
        rng = rng if rng is not None else np.random.default_rng(self.seed)
        pick = lambda xs: xs[int(rng.integers(len(xs)))]  # noqa: E731
        p = np.asarray(positions, dtype=np.float64)
        dist = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1)
        first = truth[0]
        around = [f"{_a(_lm(l)) if rng.random() < 0.5 else 'the ' + _lm(l)} {_SIDE[l.side]}" for l in first.landmarks[:2]]
        out = [f"You are standing in the {first.room}" + (f", with {' and '.join(around)}" if around else "") + "."]
        for i in range(n - 1):
            turn = turn_class(rel_next[i], around=False)  # sided turn-arounds (see turn_class)
            s = pick(_TURN[turn])
            side_lm = next((l for l in truth[i].landmarks if l.side in turn), None) if turn != "straight" else None
            if side_lm is not None:
                s += f", towards the {_lm(side_lm)}"
            s += f", and walk {_metres(dist[i])}"
            if truth[i].floor_change:
                s += " " + ("up the stairs" if truth[i].floor_change > 0 else "down the stairs")
            if truth[i].through_door:
                s += " through the doorway"
            nxt = truth[i + 1]
            if nxt.room != truth[i].room:
                s += f" into the {nxt.room}"
            s += "."
            seen = [l for l in nxt.landmarks if l.side in ("left", "right")][:1]
            if seen and i < n - 2:
                s += f" You will see {_a(_lm(seen[0]))} {_SIDE[seen[0].side]}."
            out.append(s)
        goal = truth[-1]
        lm = sorted(goal.landmarks, key=lambda l: l.distance_m or 0.0)
        if lm:
            extra = f", with the {_lm(lm[1])} {_SIDE[lm[1].side]}" if len(lm) > 1 else ""
            out.append(f"Stop there, next to the {_lm(lm[0])} {_SIDE[lm[0].side]}{extra}. That is your goal.")
        else:
            out.append(f"Stop there, inside the {goal.room}. That is your goal.")
        return " ".join(out)
