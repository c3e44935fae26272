"""On-disk response cache (SQLite) so an interrupted annotation run resumes without paying twice.

Every successful answer is committed as soon as it arrives, keyed by (model id, request key). Failed calls
(no text) are not cached, so a resumed run retries them. SQLite gives atomic writes and safe concurrent use
from the client's worker threads (one connection behind a lock).
"""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path
from typing import Sequence

from .records import AnnotationRequest, AnnotationResponse, AnnotatorClient

__all__ = ["ResponseCache", "CachedClient"]


class ResponseCache:
    """A ``(model_id, key) -> text`` store in one SQLite file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(self.path), check_same_thread=False)
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS responses (model TEXT, key TEXT, text TEXT, created REAL, "
            "PRIMARY KEY (model, key))"
        )
        self._db.commit()

    def get(self, model_id: str, key: str) -> str | None:
        with self._lock:
            row = self._db.execute(
                "SELECT text FROM responses WHERE model = ? AND key = ?", (model_id, key)
            ).fetchone()
        return None if row is None else row[0]

    def put(self, model_id: str, key: str, text: str) -> None:
        with self._lock:
            self._db.execute(
                "INSERT OR REPLACE INTO responses VALUES (?, ?, ?, ?)", (model_id, key, text, time.time())
            )
            self._db.commit()

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM responses").fetchone()[0])

    def close(self) -> None:
        with self._lock:
            self._db.close()


class CachedClient:
    """Wraps any :class:`AnnotatorClient`: answers cached requests from disk, sends only the misses.

    The inner client may call :meth:`store` for each answer as soon as it arrives (the Gemini client does,
    through its ``on_response`` hook), so even a run killed mid-batch keeps what it paid for.
    """

    def __init__(self, inner: AnnotatorClient, cache: ResponseCache) -> None:
        self.inner = inner
        self.cache = cache
        self.model_id = inner.model_id
        self.hits = 0
        self.misses = 0

    def store(self, response: AnnotationResponse) -> None:
        if response.text is not None:
            self.cache.put(self.model_id, response.key, response.text)

    def annotate(self, requests: Sequence[AnnotationRequest]) -> list[AnnotationResponse]:
        out: list[AnnotationResponse | None] = []
        todo: list[int] = []
        for i, r in enumerate(requests):
            text = self.cache.get(self.model_id, r.key)
            if text is None:
                out.append(None)
                todo.append(i)
            else:
                out.append(AnnotationResponse(key=r.key, text=text, attempts=0, cached=True))
        self.hits += len(requests) - len(todo)
        self.misses += len(todo)
        if todo:
            hook = getattr(self.inner, "on_response", "absent")
            if hook != "absent":
                self.inner.on_response = self.store  # type: ignore[attr-defined]
            try:
                fresh = self.inner.annotate([requests[i] for i in todo])
            finally:
                if hook != "absent":
                    self.inner.on_response = hook  # type: ignore[attr-defined]
            for i, resp in zip(todo, fresh, strict=True):
                self.store(resp)
                out[i] = resp
        return [o for o in out if o is not None]
