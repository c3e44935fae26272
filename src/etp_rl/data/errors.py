"""Errors raised by the episode readers and writers."""

from __future__ import annotations

from pathlib import Path

__all__ = ["EpisodeFormatError", "UnknownSplitError"]


class EpisodeFormatError(ValueError):
    """A malformed episode / ground-truth / R2R file.

    The message names the file, the episode (or GT key, or R2R ``path_id``) and the field, e.g.
    ``val_unseen.json.gz: episode 17: field 'start_position[1]': not a finite number (nan)``.
    The parts are also kept as attributes so callers and tests can inspect them.

    Args:
        reason: what is wrong.

    Keyword Args:
        file: the file being read or written (``None`` for in-memory data).
        episode_id: the episode id, GT key or R2R path id (``None`` when the error is file-level).
        field: the field path inside the episode, e.g. ``"goals[0].position[2]"``.
    """

    def __init__(
        self,
        reason: str,
        *,
        file: str | Path | None = None,
        episode_id: int | str | None = None,
        field: str | None = None,
    ) -> None:
        self.reason = reason
        self.file = None if file is None else str(file)
        self.episode_id = episode_id
        self.field = field
        parts = [self.file if self.file is not None else "<memory>"]
        if episode_id is not None:
            parts.append(f"episode {episode_id!r}")
        if field is not None:
            parts.append(f"field {field!r}")
        parts.append(reason)
        super().__init__(": ".join(parts))


class UnknownSplitError(EpisodeFormatError):
    """A split name that is neither a known benchmark split nor present on disk; lists the known ones."""
