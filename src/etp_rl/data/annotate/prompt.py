"""The annotation prompt (paper §III-A) and the parser of its answer.

One request per trajectory asks for two descriptions of every sub-task of three split schemes, so one answer
yields six instructions. As in the paper the prompt has no few-shot examples of human instructions; its only
hard constraint is the sub-task length (about 10-25 words). The answer format is JSON (the JSON *shape* is
given, not example instructions), which both the Gemini client and the offline annotator produce.
"""

from __future__ import annotations

import json
import re

from .segmentation import DESCRIPTIONS_PER_SUBTASK, SplitScheme

__all__ = [
    "SCHEME_KEYS",
    "PROMPT_VERSION",
    "AnnotationParseError",
    "build_prompt",
    "image_label",
    "parse_answer",
    "assemble_instructions",
    "prepend_turn_around",
]

SCHEME_KEYS = ("A", "B", "C", "D", "E")
PROMPT_VERSION = "etp-rl-annotate-v1"  # part of the cache key: change it when the prompt text changes
_MIN_WORDS, _MAX_WORDS = 10, 25


class AnnotationParseError(ValueError):
    """The model's answer is not the JSON asked for (recorded per trajectory, never fatal)."""


def image_label(i: int) -> str:
    """Text placed before the i-th composite image in a request."""
    return f"Image {i}:"


def build_prompt(n_viewpoints: int, schemes: tuple[SplitScheme, ...]) -> str:
    """The textual part of the request for a trajectory of ``n_viewpoints`` composites.

    Examples:
        >>> import numpy as np
        >>> from etp_rl.data.annotate.segmentation import split_schemes
        >>> p = build_prompt(4, split_schemes(4, np.random.default_rng(0)))
        >>> "10-25 words" in p and '"C"' in p
        True
    """
    lines = [
        "You are writing navigation instructions for a route through a house.",
        f"The route visits {n_viewpoints} viewpoints in order, shown as Image 0 to Image {n_viewpoints - 1}.",
        "Each image shows what the walker sees on arriving at a viewpoint: three photos stitched side by side,",
        "the left, front and right views (90 degree field of view each).",
        "A red arrow shows the direction in which the walker leaves towards the next viewpoint.",
        f"Image {n_viewpoints - 1} has no arrow: it is the goal, where the walker must stop.",
        "",
        "The route is divided into consecutive sub-tasks in three different ways (schemes).",
        "For every sub-task, write two different instructions that tell a person how to walk from its first",
        "image to its last image: the turns (where the red arrows point), the rooms passed through, and the",
        "landmarks that help to follow the route (furniture, doors, stairs). Mention only what is visible in",
        "the images and never invent objects or rooms. Address the walker directly, as spoken directions.",
        f"Each sub-task description must be about {_MIN_WORDS}-{_MAX_WORDS} words. The two descriptions of a "
        "sub-task must use different words and sentence structure.",
        "The last sub-task of each scheme ends at the goal: say where to stop.",
        "",
    ]
    for key, sch in zip(SCHEME_KEYS, schemes, strict=False):
        parts = ", ".join(f"{key}{s + 1} = images {t.start}-{t.end}" for s, t in enumerate(sch.subtasks))
        lines.append(f"Scheme {key} ({len(sch.subtasks)} sub-task{'s' if len(sch.subtasks) > 1 else ''}): {parts}.")
    shape = ", ".join(
        f'"{key}": [' + ", ".join('["...", "..."]' for _ in sch.subtasks) + "]"
        for key, sch in zip(SCHEME_KEYS, schemes, strict=False)
    )
    lines += [
        "",
        "Answer with JSON only, one list per scheme holding, for each of its sub-tasks in order, the two",
        f"descriptions: {{{shape}}}",
    ]
    return "\n".join(lines)


_FENCE = re.compile(r"^\s*```(?:json)?\s*|\s*```\s*$", re.IGNORECASE)


def parse_answer(text: str, schemes: tuple[SplitScheme, ...]) -> list[list[list[str]]]:
    """Parse a model answer into ``[scheme][subtask][description]`` strings.

    Raises:
        AnnotationParseError: not JSON, a scheme missing, wrong sub-task count, or an empty description.
    """
    if not isinstance(text, str) or not text.strip():
        raise AnnotationParseError("empty answer")
    body = _FENCE.sub("", text.strip())
    try:
        data = json.loads(body)
    except json.JSONDecodeError as e:
        m = re.search(r"\{.*\}", body, re.DOTALL)  # tolerate prose around the JSON object
        if m is None:
            raise AnnotationParseError(f"answer is not JSON: {e}") from None
        try:
            data = json.loads(m.group(0))
        except json.JSONDecodeError as e2:
            raise AnnotationParseError(f"answer is not JSON: {e2}") from None
    if not isinstance(data, dict):
        raise AnnotationParseError(f"answer must be a JSON object, got {type(data).__name__}")
    out: list[list[list[str]]] = []
    for key, sch in zip(SCHEME_KEYS, schemes, strict=False):
        if key not in data:
            raise AnnotationParseError(f"scheme {key!r} missing from the answer")
        subs = data[key]
        if not isinstance(subs, list) or len(subs) != len(sch.subtasks):
            raise AnnotationParseError(
                f"scheme {key!r}: expected {len(sch.subtasks)} sub-task lists, got "
                f"{len(subs) if isinstance(subs, list) else type(subs).__name__}"
            )
        rows = []
        for s, descs in enumerate(subs):
            if (
                not isinstance(descs, list)
                or len(descs) != DESCRIPTIONS_PER_SUBTASK
                or not all(isinstance(d, str) and d.strip() for d in descs)
            ):
                raise AnnotationParseError(
                    f"scheme {key!r} sub-task {s + 1}: expected {DESCRIPTIONS_PER_SUBTASK} non-empty strings"
                )
            rows.append([" ".join(d.split()) for d in descs])
        out.append(rows)
    return out


def _sentence(s: str) -> str:
    s = s.strip()
    return s if s[-1:] in ".!?" else s + "."


def assemble_instructions(parsed: list[list[list[str]]]) -> list[str]:
    """Concatenate description ``j`` of every sub-task of each scheme: 2 per scheme, scheme-major order."""
    out = []
    for scheme in parsed:
        for j in range(DESCRIPTIONS_PER_SUBTASK):
            out.append(" ".join(_sentence(sub[j]) for sub in scheme))
    return out


def prepend_turn_around(instruction: str) -> str:
    """Paper §III-A: after a backward first move, "Turn around, " is prepended to the answer."""
    s = instruction.strip()
    if len(s) > 1 and s[0].isupper() and not s[1].isupper():
        s = s[0].lower() + s[1:]
    return "Turn around, " + s
