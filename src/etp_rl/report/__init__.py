"""An HTML page of ``stage=eval`` folders: ``python -m etp_rl.report DIR [DIR ...]``; docs/report.md."""

from __future__ import annotations

from etp_rl.report.failure import FAILURE_KINDS, failure_kind
from etp_rl.report.trace import TraceWriter, episode_trace

__all__ = ["FAILURE_KINDS", "TraceWriter", "episode_trace", "failure_kind", "write_report"]


def write_report(folders, **kwargs):
    """See :func:`etp_rl.report.page.write_report` (imported on use: the page builder pulls in matplotlib)."""
    from etp_rl.report.page import write_report as _write  # noqa: PLC0415

    return _write(folders, **kwargs)
