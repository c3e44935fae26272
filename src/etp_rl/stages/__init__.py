"""stages layer (see docs/architecture.md §2)."""

from __future__ import annotations

__all__: list[str] = []
