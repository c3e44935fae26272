"""Vocabulary and phrasing statistics of an instruction set, with one tokenizer (lower-case words).

    python -m etp_rl.data.language_stats envs/house_r2rlang/r2r/train/train.json.gz
    python -m etp_rl.data.language_stats --sample 3000 <data root>/r2r/R2R_train.json   # at equal size

Distinct words (and those seen at least twice: people's once-only words are mostly typos), distinct word
trigrams (within an instruction), trigrams per instruction (distinct trigrams / instructions) and words per
instruction; the tokenizer is ``re.findall(r"[a-z]+", text.lower())``, the one the house world generator
writes its vocabularies with. Distinct counts grow with the number of instructions, so compare sets of one
size (``--sample``). For house-world episode files (their ``info.rooms`` lists the rooms of the path) it also
reports ``goal_room_named``: the share of instructions that name the path's final room.
"""

from __future__ import annotations

import argparse
import json
import random
import re
from collections import Counter
from collections.abc import Iterable

__all__ = ["goal_room_named", "language_stats", "main"]

_WORD = re.compile(r"[a-z]+")


def language_stats(texts: Iterable[str]) -> dict:
    """``instructions``, ``distinct_words``, ``words_seen_twice``/``_5_times``, ``distinct_trigrams``,
    ``trigrams_per_instruction``, ``words_mean``, ``words_p5``/``words_p95`` and the share of instructions with
    20-35 words."""
    vocab: Counter = Counter()
    tri: set[tuple[str, str, str]] = set()
    lens: list[int] = []
    for t in texts:
        w = _WORD.findall(t.lower())
        lens.append(len(w))
        vocab.update(w)
        tri.update(zip(w, w[1:], w[2:]))
    n = len(lens)
    if not n:
        return {"instructions": 0}
    s = sorted(lens)
    return {"instructions": n, "distinct_words": len(vocab),
            "words_seen_twice": sum(c >= 2 for c in vocab.values()),
            "words_seen_5_times": sum(c >= 5 for c in vocab.values()), "distinct_trigrams": len(tri),
            "trigrams_per_instruction": round(len(tri) / n, 2), "words_mean": round(sum(lens) / n, 1),
            "words_p5": s[int(0.05 * (n - 1))], "words_p95": s[int(0.95 * (n - 1))],
            "share_20_35_words": round(sum(20 <= x <= 35 for x in lens) / n, 3)}


def goal_room_named(pairs: Iterable[tuple[str, str]]) -> float:
    """Share of ``(instruction, goal room type)`` pairs whose instruction names the goal room with one of the R2R
    room phrases (``r2r_words.ROOM_PHRASES``: "washroom" names a bathroom)."""
    from etp_rl.data.speakers.r2r_words import ROOM_PHRASES, match_phrases, words

    hits = [room in {ROOM_PHRASES[m[2]] for m in match_phrases(words(text), ROOM_PHRASES)} for text, room in pairs]
    return round(sum(hits) / len(hits), 3) if hits else 0.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", help="R2R-CE episode files (.json.gz) or R2R json files")
    ap.add_argument("--sample", type=int, default=None, metavar="N",
                    help="statistics of N instructions drawn at random (without replacement) from each file")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample")
    args = ap.parse_args(argv)
    if args.sample is not None and args.sample < 1:
        ap.error(f"--sample must be a positive number of instructions, got {args.sample}")
    from etp_rl.data.vlnce_files import load_episodes

    for f in args.files:
        goals: list[str | None]
        if f.endswith(".json.gz"):
            eps = load_episodes(f).episodes
            texts = [e.instruction.instruction_text for e in eps]
            goals = [(e.info or {}).get("rooms", [None])[-1] for e in eps]
        else:
            with open(f) as fh:
                texts = [t for e in json.load(fh) for t in e["instructions"]]
            goals = [None] * len(texts)
        if args.sample is not None:
            if args.sample > len(texts):
                ap.error(f"--sample {args.sample}: {f} holds only {len(texts)} instructions")
            idx = random.Random(args.seed).sample(range(len(texts)), args.sample)
            texts, goals = [texts[i] for i in idx], [goals[i] for i in idx]
        out = {"file": f, **language_stats(texts)}
        if texts and all(g is not None for g in goals):
            out["goal_room_named"] = goal_room_named(zip(texts, goals))
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
