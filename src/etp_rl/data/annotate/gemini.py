"""Gemini client through Google's official SDK (``google-genai``; ``pip install etp-rl[gemini]``).

Paper §III-A used the Gemini 2.0 Flash API. Requests are sent in batches of ``concurrency`` parallel calls,
globally rate-limited (``requests_per_minute``), retried with exponential back-off and jitter on transient
failures (HTTP 408/429/5xx, network errors), and answered per request: a failure becomes an
:class:`AnnotationResponse` with ``error`` set, never an exception. Wrap it in
:class:`~etp_rl.data.annotate.cache.CachedClient` (``make_client`` does) to resume interrupted runs for free.

``base_url`` points the SDK at another endpoint (the tests use a local fake HTTP server).
"""

from __future__ import annotations

import importlib.util
import io
import logging
import os
import random
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, Sequence

import numpy as np

from .prompt import image_label
from .records import AnnotationRequest, AnnotationResponse

__all__ = ["GeminiClient", "RateLimiter", "RETRYABLE_HTTP_CODES", "png_bytes"]

log = logging.getLogger(__name__)
_has_genai = importlib.util.find_spec("google.genai") is not None if importlib.util.find_spec("google") else False

RETRYABLE_HTTP_CODES = frozenset({408, 429, 500, 502, 503, 504})


def png_bytes(image: np.ndarray) -> bytes:
    """Encode an ``[H, W, 3]`` uint8 image as PNG."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


class RateLimiter:
    """At most ``per_minute`` acquisitions per minute, spaced evenly, shared by all threads."""

    def __init__(
        self,
        per_minute: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if per_minute <= 0:
            raise ValueError(f"requests_per_minute must be > 0, got {per_minute}")
        self.interval = 60.0 / per_minute
        self._clock, self._sleep = clock, sleep
        self._next = -float("inf")
        self._lock = threading.Lock()

    def acquire(self) -> None:
        with self._lock:  # reserve the next free slot, then wait for it outside the lock
            now = self._clock()
            slot = max(now, self._next)
            self._next = slot + self.interval
        if slot > now:
            self._sleep(slot - now)


def _is_transient(exc: BaseException) -> bool:
    """Network-level errors of any HTTP stack the SDK uses (httpx, httpx2, requests, aiohttp)."""
    if isinstance(exc, (ConnectionError, TimeoutError)):
        return True
    names = {c.__name__ for c in type(exc).__mro__}
    return bool(names & {"TransportError", "TimeoutException", "ConnectionError", "ConnectError", "Timeout"})


class GeminiClient:
    """Annotates trajectories with a Gemini model.

    Args:
        model: model id (paper: Gemini 2.0 Flash).

    Keyword Args:
        api_key: the key; default ``$GEMINI_API_KEY`` then ``$GOOGLE_API_KEY``.
        base_url: override the API endpoint (tests: a local fake server).
        temperature: sampling temperature (diversity between the two descriptions comes from the prompt).
        max_output_tokens: answer budget (six instructions of ~50 words fit in ~1k tokens).
        concurrency: parallel requests per batch.
        requests_per_minute: global rate limit (free-tier Flash: 15; paid: much higher).
        max_retries: retries after the first attempt for transient failures.
        initial_backoff_s, max_backoff_s: exponential back-off ``initial * 2**attempt`` capped, full jitter.
        timeout_s: per-request HTTP timeout.
        seed: seeds the back-off jitter.
        sleep, clock: injectable for tests.
        client: an already built ``google.genai.Client`` (skips key handling).

    Examples:
        >>> GeminiClient(api_key="k", base_url="http://127.0.0.1:9").model_id  # doctest: +SKIP
        'gemini-2.0-flash'
    """

    def __init__(
        self,
        model: str = "gemini-2.0-flash",
        *,
        api_key: str | None = None,
        base_url: str | None = None,
        temperature: float = 1.0,
        max_output_tokens: int = 2048,
        concurrency: int = 4,
        requests_per_minute: float = 60.0,
        max_retries: int = 5,
        initial_backoff_s: float = 2.0,
        max_backoff_s: float = 60.0,
        timeout_s: float = 120.0,
        seed: int = 0,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
        client: Any = None,
    ) -> None:
        if not _has_genai:
            raise ImportError(
                "GeminiClient needs Google's SDK: pip install 'etp-rl[gemini]' (or pip install google-genai)"
            )
        from google import genai
        from google.genai import types

        self._types = types
        self.model_id = model
        self.temperature = float(temperature)
        self.max_output_tokens = int(max_output_tokens)
        self.concurrency = max(1, int(concurrency))
        self.max_retries = int(max_retries)
        self.initial_backoff_s, self.max_backoff_s = float(initial_backoff_s), float(max_backoff_s)
        self._sleep = sleep
        self._rng = random.Random(seed)
        self._rng_lock = threading.Lock()
        self.limiter = RateLimiter(requests_per_minute, clock=clock, sleep=sleep)
        self.on_response: Callable[[AnnotationResponse], None] | None = None
        if client is None:
            key = api_key or os.environ.get("GEMINI_API_KEY") or os.environ.get("GOOGLE_API_KEY")
            if not key:
                raise ValueError(
                    "GeminiClient needs an API key: pass api_key=... or set $GEMINI_API_KEY; "
                    "without one use the offline LocalAnnotator (the default)"
                )
            http = types.HttpOptions(base_url=base_url, timeout=int(timeout_s * 1000))  # SDK timeout is ms
            client = genai.Client(api_key=key, http_options=http)  # SDK retries off: we retry ourselves
        self._client = client

    # ------------------------------------------------------------------ one request
    def _contents(self, req: AnnotationRequest) -> list[Any]:
        parts: list[Any] = [req.prompt]
        for i, img in enumerate(req.composites):
            parts.append(image_label(i))
            parts.append(self._types.Part.from_bytes(data=png_bytes(img), mime_type="image/png"))
        return parts

    def _backoff(self, attempt: int) -> float:
        with self._rng_lock:
            u = self._rng.random()
        return u * min(self.max_backoff_s, self.initial_backoff_s * 2.0**attempt)

    def _one(self, req: AnnotationRequest) -> AnnotationResponse:
        from google.genai import errors

        config = self._types.GenerateContentConfig(
            temperature=self.temperature,
            max_output_tokens=self.max_output_tokens,
            response_mime_type="application/json",
        )
        try:
            contents = self._contents(req)
        except Exception as e:  # bad image array: record, do not crash
            return AnnotationResponse(key=req.key, text=None, error=f"encode: {e}", attempts=0)
        last = "unknown"
        for attempt in range(self.max_retries + 1):
            self.limiter.acquire()
            try:
                r = self._client.models.generate_content(model=self.model_id, contents=contents, config=config)
                text = r.text
                if text:
                    return AnnotationResponse(key=req.key, text=text, attempts=attempt + 1)
                reason = getattr((r.candidates or [None])[0], "finish_reason", None)
                return AnnotationResponse(
                    key=req.key, text=None, error=f"empty answer (finish_reason={reason})", attempts=attempt + 1
                )
            except errors.APIError as e:
                last = f"HTTP {e.code}: {e.message or e.status}"
                if e.code not in RETRYABLE_HTTP_CODES:
                    return AnnotationResponse(key=req.key, text=None, error=last, attempts=attempt + 1)
            except Exception as e:  # network or SDK error: retry if transient, else record
                last = f"{type(e).__name__}: {e}"
                if not _is_transient(e):
                    return AnnotationResponse(key=req.key, text=None, error=last, attempts=attempt + 1)
            if attempt < self.max_retries:
                delay = self._backoff(attempt)
                log.warning("gemini %s: %s; retry %d in %.1fs", req.traj_id, last, attempt + 1, delay)
                self._sleep(delay)
        return AnnotationResponse(
            key=req.key, text=None, error=f"gave up after {self.max_retries + 1} attempts: {last}",
            attempts=self.max_retries + 1,
        )

    def _one_and_notify(self, req: AnnotationRequest) -> AnnotationResponse:
        resp = self._one(req)
        if self.on_response is not None:
            self.on_response(resp)  # e.g. CachedClient.store: persist as soon as it is paid for
        return resp

    # ------------------------------------------------------------------ batches
    def annotate(self, requests: Sequence[AnnotationRequest]) -> list[AnnotationResponse]:
        """Answer ``requests`` in order, ``concurrency`` calls in flight at a time."""
        if self.concurrency == 1 or len(requests) <= 1:
            return [self._one_and_notify(r) for r in requests]
        with ThreadPoolExecutor(max_workers=self.concurrency) as pool:
            return list(pool.map(self._one_and_notify, requests))
