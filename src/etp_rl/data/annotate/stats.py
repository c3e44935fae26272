"""Dataset statistics of an instruction set (paper §III-A: mean length went from 31 to 48 words)."""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Iterable

__all__ = ["TextStats", "text_stats", "AnnotationStats", "words"]

_WORD = re.compile(r"[a-z]+(?:'[a-z]+)?")


def words(text: str) -> list[str]:
    """Lower-case word tokens (letters and apostrophes; punctuation and digits dropped)."""
    return _WORD.findall(text.lower())


@dataclass(frozen=True)
class TextStats:
    instructions: int
    mean_words: float
    vocab_size: int


def text_stats(texts: Iterable[str]) -> TextStats:
    """Count, mean word length and vocabulary size of ``texts``."""
    n, total, vocab = 0, 0, set()
    for t in texts:
        w = words(t)
        n += 1
        total += len(w)
        vocab.update(w)
    return TextStats(instructions=n, mean_words=total / n if n else 0.0, vocab_size=len(vocab))


@dataclass
class AnnotationStats:
    """What an annotation run did; ``report()`` renders it as Markdown."""

    model_id: str = ""
    trajectories_in: int = 0
    annotated: int = 0
    dropped_arrow_out_of_view: int = 0
    turn_around: int = 0
    parse_failures: int = 0
    client_errors: int = 0
    cache_hits: int = 0
    instructions: int = 0
    instructions_per_trajectory: float = 0.0
    mean_words: float = 0.0
    vocab_size: int = 0
    source_mean_words: float | None = None
    source_vocab_size: int | None = None
    failures: dict[str, str] = field(default_factory=dict)  # traj id -> last error / parse message

    def as_dict(self) -> dict:
        return asdict(self)

    def report(self) -> str:
        n = max(self.trajectories_in, 1)
        rows = [
            ("model", self.model_id),
            ("trajectories in", self.trajectories_in),
            ("annotated", self.annotated),
            ("dropped: arrow outside the composite after v0",
             f"{self.dropped_arrow_out_of_view} ({100 * self.dropped_arrow_out_of_view / n:.1f}%)"),
            ("backward first move (\"Turn around, \" prepended)", self.turn_around),
            ("parse failures", self.parse_failures),
            ("client errors", self.client_errors),
            ("answers from cache", self.cache_hits),
            ("instructions", self.instructions),
            ("instructions per trajectory", f"{self.instructions_per_trajectory:.2f}"),
            ("mean words per instruction", f"{self.mean_words:.1f}"),
            ("vocabulary size", self.vocab_size),
        ]
        if self.source_mean_words is not None:
            rows += [("source instructions: mean words", f"{self.source_mean_words:.1f}"),
                     ("source instructions: vocabulary size", self.source_vocab_size)]
        return "| statistic | value |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows) + "\n"
