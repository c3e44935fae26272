"""``python -m etp_rl.report DIR [DIR ...]``: write report.html (one folder) or compare.html (several)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from etp_rl.report.page import write_report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m etp_rl.report", description=__doc__)
    ap.add_argument("folders", nargs="+", help="stage=eval folders as [NAME=]DIR; the first is the baseline")
    ap.add_argument("--out", type=Path, default=None,
                    help="page path (default: <first>/report.html; <first>/compare.html for several folders)")
    ap.add_argument("--panoramas", type=int, default=24,
                    help="episodes that get panorama strips (house world; 0: none). Default 24")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    names, dirs = [], []
    for tok in a.folders:
        name, sep, d = tok.partition("=")
        names.append(name if sep else None)
        dirs.append(Path(d if sep else tok))
    out = write_report(dirs, out=a.out, names=names, panoramas=a.panoramas)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
