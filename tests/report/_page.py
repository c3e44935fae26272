"""The data a report page inlines (its ``report-data`` script), for the report tests."""

from __future__ import annotations

import json
import re
from pathlib import Path


def page_data(page: Path) -> dict:
    m = re.search(r'<script id="report-data" type="application/json">(.*?)</script>', page.read_text(), re.S)
    return json.loads(m.group(1))
