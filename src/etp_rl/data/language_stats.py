"""Vocabulary and phrasing statistics of an instruction set, with one tokenizer (lower-case words).

    python -m etp_rl.data.language_stats envs/house_r2rlang/r2r/train/train.json.gz

Distinct words, distinct word trigrams (within an instruction), trigrams per instruction (distinct trigrams /
instructions) and words per instruction; the tokenizer is ``re.findall(r"[a-z]+", text.lower())``, the one
the house world generator writes its vocabularies with.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Iterable

__all__ = ["language_stats", "main"]

_WORD = re.compile(r"[a-z]+")


def language_stats(texts: Iterable[str]) -> dict:
    """``instructions``, ``distinct_words``, ``distinct_trigrams``, ``trigrams_per_instruction``,
    ``words_mean``, ``words_p5``/``words_p95`` and the share of instructions with 20-35 words."""
    vocab: set[str] = set()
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
    return {"instructions": n, "distinct_words": len(vocab), "distinct_trigrams": len(tri),
            "trigrams_per_instruction": round(len(tri) / n, 2), "words_mean": round(sum(lens) / n, 1),
            "words_p5": s[int(0.05 * (n - 1))], "words_p95": s[int(0.95 * (n - 1))],
            "share_20_35_words": round(sum(20 <= x <= 35 for x in lens) / n, 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", help="R2R-CE episode files (.json.gz) or R2R json files")
    args = ap.parse_args(argv)
    from etp_rl.data.vlnce_files import load_episodes

    for f in args.files:
        if f.endswith(".json.gz"):
            texts = [e.instruction.instruction_text for e in load_episodes(f).episodes]
        else:
            with open(f) as fh:
                texts = [t for e in json.load(fh) for t in e["instructions"]]
        print(json.dumps({"file": f, **language_stats(texts)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
