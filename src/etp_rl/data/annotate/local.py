"""Offline local annotator: the default model client, no API key needed.

It answers the same requests as the Gemini client, in the same JSON format, but instead of looking at the
pixels it reads the ground truth of the composites from the world (``AnnotationRequest.truth``: the room of
each viewpoint and the landmarks visible in its left/front/right views) and the red arrows' directions
(``rel_next``). Every statement it writes is true of the trajectory (no hallucination); diversity comes from
two sentence plans per sub-task and seeded synonym choice, so the pipeline runs end to end without a key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..turns import turn_class
from .records import AnnotationRequest, AnnotationResponse, Landmark, ViewpointTruth
from .segmentation import SubTask

__all__ = ["LocalAnnotator"]

_TURN = {
    "straight": (["walk straight", "go straight", "continue forward", "keep going ahead", "head straight"]),
    "slight_left": (["bear left", "veer slightly left", "go slightly left", "angle left"]),
    "slight_right": (["bear right", "veer slightly right", "go slightly right", "angle right"]),
    "left": (["turn left", "make a left", "go left", "take a left turn"]),
    "right": (["turn right", "make a right", "go right", "take a right turn"]),
    "sharp_left": (["turn sharply left", "make a hard left", "turn back to the left"]),
    "sharp_right": (["turn sharply right", "make a hard right", "turn back to the right"]),
    "around": (["turn around", "turn all the way around", "turn back the way you came"]),
}
_ENTER = ["enter the {r}", "walk into the {r}", "go into the {r}", "step into the {r}", "move into the {r}"]
_STAIRS = {1: ["go up the stairs", "climb the stairs", "walk up the staircase"],
           -1: ["go down the stairs", "walk down the stairs", "descend the staircase"]}
_DOOR = ["through the doorway", "through the door", "through the open door"]
_PAST = ["past the {l}", "passing the {l}", "by the {l}"]
_AT = ["at the {l}", "near the {l}", "beside the {l}"]
_STOP = ["stop next to the {l}", "wait by the {l}", "stop in front of the {l}", "come to a stop near the {l}"]
_STOP_ROOM = ["stop in the {r}", "wait inside the {r}", "stop once you are in the {r}"]
_THEN = [", then ", " and ", ". Then ", ", and then "]


def _lm(l: Landmark) -> str:
    return f"{l.colour} {l.name}" if l.colour else l.name


@dataclass
class _Move:
    turn: str
    enter: str | None
    stairs: int
    door: bool
    at: Landmark | None  # landmark on the side of the turn at the start of the move
    past: Landmark | None  # landmark ahead, seen on arrival


class LocalAnnotator:
    """Writes two true, differently worded descriptions per sub-task from the world's ground truth.

    Args:
        seed: base seed; each request's choices are seeded by ``(seed, request key)`` so answers are stable.
        max_words: soft cap per sub-task description (the prompt asks for 10-25 words).

    Examples:
        >>> LocalAnnotator().model_id
        'local-annotator-v1'
    """

    model_id = "local-annotator-v1"

    def __init__(self, seed: int = 0, max_words: int = 25) -> None:
        self.seed = int(seed)
        self.max_words = int(max_words)

    def annotate(self, requests: Sequence[AnnotationRequest]) -> list[AnnotationResponse]:
        out = []
        for r in requests:
            if r.truth is None or len(r.truth) != len(r.composites):
                out.append(AnnotationResponse(
                    key=r.key, text=None, error=f"trajectory {r.traj_id}: the local annotator needs one "
                    "ViewpointTruth per composite (request.truth)"))
                continue
            digest = hashlib.sha256(f"{self.seed}:{r.key}".encode()).digest()
            rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
            answer = {}
            from .prompt import SCHEME_KEYS

            for key, sch in zip(SCHEME_KEYS, r.schemes, strict=False):
                n_vp = len(r.composites)
                answer[key] = [[self._describe(r, t, rng, plan, t.end == n_vp - 1) for plan in (0, 1)]
                               for t in sch.subtasks]
            out.append(AnnotationResponse(key=r.key, text=json.dumps(answer)))
        return out

    # ------------------------------------------------------------------ facts -> clauses
    def _moves(self, r: AnnotationRequest, t: SubTask) -> list[_Move]:
        truth: tuple[ViewpointTruth, ...] = r.truth  # type: ignore[assignment]
        moves = []
        for i in range(t.start, t.end):
            turn = turn_class(r.rel_next[i])
            side = "left" if "left" in turn else "right" if "right" in turn else "front"
            at = next((l for l in truth[i].landmarks if l.side == side), None) if side != "front" else None
            past = next((l for l in truth[i + 1].landmarks if l.side == "front"), None)
            enter = truth[i + 1].room if truth[i + 1].room != truth[i].room else None
            moves.append(_Move(turn, enter, truth[i].floor_change, truth[i].through_door, at, past))
        return moves

    def _clauses(self, moves: list[_Move], rng: np.random.Generator, plan: int) -> list[tuple[int, str]]:
        """(priority, text) clauses; priority 0 = must keep (turns, rooms, stairs), 1 = optional detail."""
        pick = lambda xs: xs[int(rng.integers(len(xs)))]  # noqa: E731
        out: list[tuple[int, str]] = []
        prev_straight = False
        for m in moves:
            if m.stairs:
                out.append((0, pick(_STAIRS[m.stairs])))
                prev_straight = False
                continue
            straight = m.turn == "straight"
            head = ""
            if not (straight and prev_straight):
                head = pick(_TURN[m.turn])
                if m.at is not None and not straight:
                    head += " " + pick(_AT).format(l=_lm(m.at) if plan == 0 else m.at.name)
            if m.door:
                head = f"{head} {pick(_DOOR)}" if head else "go " + pick(_DOOR)
            if m.enter:
                head = f"{head} and {pick(_ENTER).format(r=m.enter)}" if head else pick(_ENTER).format(r=m.enter)
            elif m.past is not None and (plan == 1 or straight) and (m.at is None or m.at.name != m.past.name):
                past = pick(_PAST).format(l=_lm(m.past) if plan == 1 else m.past.name)
                head = f"{head} {past}" if head else "walk " + past
            if head:
                pri = 0 if (not straight or m.enter or m.door) else 1
                out.append((pri, head))
            prev_straight = straight
        return out

    def _describe(self, r: AnnotationRequest, t: SubTask, rng: np.random.Generator, plan: int, last: bool) -> str:
        moves = self._moves(r, t)
        clauses = self._clauses(moves, rng, plan)
        pick = lambda xs: xs[int(rng.integers(len(xs)))]  # noqa: E731
        stop = None
        if last:
            truth: tuple[ViewpointTruth, ...] = r.truth  # type: ignore[assignment]
            goal = truth[t.end]
            lm = next(iter(sorted(goal.landmarks, key=lambda l: l.distance_m or 0.0)), None)
            stop = (pick(_STOP).format(l=_lm(lm)) if (lm is not None and plan == 0)
                    else pick(_STOP_ROOM).format(r=goal.room))
        # keep within the word budget: drop optional clauses first, then merge
        def text(cl: list[tuple[int, str]]) -> str:
            items = [c for _, c in cl] + ([stop] if stop else [])
            if not items:
                return "Walk straight ahead"
            s = items[0]
            for c in items[1:]:
                s += pick(_THEN) + c
            return s[0].upper() + s[1:]

        s = text(clauses)
        while len(s.split()) > self.max_words and any(p == 1 for p, _ in clauses):
            j = max(i for i, (p, _) in enumerate(clauses) if p == 1)
            clauses = clauses[:j] + clauses[j + 1:]
            s = text(clauses)
        while len(s.split()) > self.max_words and len(clauses) > 1:
            clauses = clauses[:-1] if plan == 0 else clauses[1:]
            s = text(clauses)
        if len(s.split()) < 6 and moves:  # very short sub-task: add the room context (true, harmless)
            room = r.truth[t.start].room  # type: ignore[index]
            s = f"{s} in the {room}" if plan == 0 else f"From the {room}, {s[0].lower()}{s[1:]}"
        return s + "."
