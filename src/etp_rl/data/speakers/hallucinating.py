"""Prevalent-like speaker: concise R2R-style instructions that name wrong landmarks, turns or rooms.

Prevalent's speaker-generated instructions (Hao et al., CVPR 2020) are fluent but often wrong: ETP-R1
(paper §III-A, Fig. 2) re-annotates them because of these hallucinations. This speaker reproduces that noise at
configurable rates so the data ablation (R2R+P vs R2R+G) can be replayed: each landmark mention is replaced
by one absent from the route with probability ``landmark_rate``, each turn direction is flipped with
``turn_rate``, each room name is replaced with ``room_rate``. ``speak_with_errors`` also returns what it changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..annotate.records import ViewpointTruth
from ..turns import turn_class
from .description import PathDescription

__all__ = ["HallucinatingSpeaker", "HallucinationConfig", "Hallucinations"]

# R2R's most frequent object and place words (docs/data.md "What R2R instructions talk about")
OBJECT_VOCAB = ("door", "table", "bed", "chair", "couch", "sink", "fireplace", "rug", "counter", "desk", "painting",
                "mirror", "window", "plant", "piano", "railing")
ROOM_VOCAB = ("hallway", "bedroom", "bathroom", "kitchen", "dining room", "living room", "closet", "office",
              "laundry room", "patio")
_FLIP = {"left": "right", "right": "left", "slight_left": "slight_right", "slight_right": "slight_left",
         "sharp_left": "sharp_right", "sharp_right": "sharp_left", "straight": "straight"}
_TURN = {"straight": ["walk straight", "go forward", "continue straight"],
         "slight_left": ["bear left", "veer left"], "slight_right": ["bear right", "veer right"],
         "left": ["turn left", "go left"], "right": ["turn right", "go right"],
         "sharp_left": ["turn around to the left"], "sharp_right": ["turn around to the right"]}


@dataclass(frozen=True)
class HallucinationConfig:
    """Error rates of the speaker (per mention)."""

    landmark_rate: float = 0.3
    """probability that a landmark mention names an object absent from the route."""
    turn_rate: float = 0.15
    """probability that a left/right turn is said the wrong way round."""
    room_rate: float = 0.15
    """probability that a room name is replaced by another room type."""

    def __post_init__(self) -> None:
        for k in ("landmark_rate", "turn_rate", "room_rate"):
            v = getattr(self, k)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"HallucinationConfig.{k} must be in [0, 1], got {v}")


@dataclass(frozen=True)
class Hallucinations:
    """What the speaker changed, with the number of mentions of each kind."""

    landmarks_wrong: int
    landmarks: int
    turns_wrong: int
    turns: int
    rooms_wrong: int
    rooms: int


class HallucinatingSpeaker:
    """Concise instructions with injected errors.

    Examples:
        >>> from etp_rl.data.annotate import Landmark, ViewpointTruth
        >>> t = [ViewpointTruth("hallway", (Landmark("sofa", "left"),)), ViewpointTruth("kitchen")]
        >>> text, h = HallucinatingSpeaker(HallucinationConfig(1.0, 1.0, 1.0)).speak_facts_with_errors(t, [1.57])
        >>> "left" in text, "sofa" in text, h.turns_wrong
        (False, False, 1)
    """

    task_id = 3  # augmented (speaker-generated) data

    def __init__(self, cfg: HallucinationConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or HallucinationConfig()
        self.seed = int(seed)

    def speak(self, desc: PathDescription, rng: np.random.Generator | None = None) -> str:
        """One (noisy) instruction for a path description, like ``ConciseSpeaker.speak``."""
        return self.speak_with_errors(desc, rng)[0]

    def speak_with_errors(
        self, desc: PathDescription, rng: np.random.Generator | None = None
    ) -> tuple[str, Hallucinations]:
        """The instruction and what was changed, from the description's per-viewpoint form."""
        if not desc.viewpoints:
            raise ValueError("HallucinatingSpeaker needs PathDescription.viewpoints/rel_next (per-viewpoint form)")
        return self.speak_facts_with_errors(desc.viewpoints, desc.rel_next, rng)

    def speak_facts_with_errors(
        self, truth: Sequence[ViewpointTruth], rel_next: Sequence[float], rng: np.random.Generator | None = None
    ) -> tuple[str, Hallucinations]:
        """The instruction and the :class:`Hallucinations` injected into it."""
        n = len(truth)
        if len(rel_next) != n - 1 or n < 2:
            raise ValueError(f"HallucinatingSpeaker: {n} viewpoints need {n - 1} turns, got {len(rel_next)}")
        rng = rng if rng is not None else np.random.default_rng(self.seed)
        pick = lambda xs: xs[int(rng.integers(len(xs)))]  # noqa: E731
        c = self.cfg
        present = {l.name for t in truth for l in t.landmarks}
        absent_objs = [o for o in OBJECT_VOCAB if o not in present] or list(OBJECT_VOCAB)
        cnt = dict(lw=0, l=0, tw=0, t=0, rw=0, r=0)

        def landmark(name: str) -> str:
            cnt["l"] += 1
            if rng.random() < c.landmark_rate:
                cnt["lw"] += 1
                return pick(absent_objs)
            return name

        def room(name: str) -> str:
            cnt["r"] += 1
            if rng.random() < c.room_rate:
                cnt["rw"] += 1
                return pick([r for r in ROOM_VOCAB if r != name])
            return name

        clauses = []
        for i in range(n - 1):
            turn = turn_class(rel_next[i], around=False)  # RxR-like's classes (see turn_class)
            if turn != "straight":
                cnt["t"] += 1
                if rng.random() < c.turn_rate:
                    cnt["tw"] += 1
                    turn = _FLIP[turn]
            if turn == "straight" and clauses and clauses[-1].startswith(("walk straight", "go forward")):
                continue
            s = pick(_TURN[turn])
            side = "left" if "left" in turn else "right" if "right" in turn else "front"
            lm = next((l for l in truth[i].landmarks if l.side == side), None)
            if lm is not None and rng.random() < 0.7:
                s += f" {'past' if side == 'front' else 'at'} the {landmark(lm.name)}"
            if truth[i + 1].room != truth[i].room:
                s += f" into the {room(truth[i + 1].room)}"
            clauses.append(s)
        goal = truth[-1]
        lm = next(iter(goal.landmarks), None)
        clauses.append(f"stop by the {landmark(lm.name)}" if lm is not None else f"stop in the {room(goal.room)}")
        text = ", ".join(clauses[:-1]) + (" and " if len(clauses) > 1 else "") + clauses[-1] + "."
        text = text[0].upper() + text[1:]
        return text, Hallucinations(cnt["lw"], cnt["l"], cnt["tw"], cnt["t"], cnt["rw"], cnt["r"])
