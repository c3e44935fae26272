"""Check a data root against the manifest of expected real-data files (path, size, sha256, provenance).

Users of the original VLN projects lost days to missing or silently changed data files; this says, per file,
whether it is present and intact, and for anything missing or altered, where the official copy comes from.

    python -m etp_rl.data.verify [--root DIR] [--quick] [--group r2r_ce] [--json]

Exit status 0 when every expected file is present and intact, 1 otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from etp_rl.paths import DATA_ROOT_ENV, data_root

__all__ = ["Manifest", "VerifyReport", "format_report", "load_manifest", "main", "verify"]

logger = logging.getLogger(__name__)

DEFAULT_MANIFEST = "shared_data.json"


@dataclass(frozen=True)
class Manifest:
    """Expected files: ``files`` rows ``{path, sha256, size, group}``; ``groups`` give provenance per group."""

    name: str
    groups: dict[str, dict[str, str]]
    files: list[dict]


def load_manifest(path: str | Path | None = None) -> Manifest:
    """Read a manifest JSON (default: the packaged ``data/manifests/shared_data.json``)."""
    if path is None:
        text = resources.files("etp_rl.data").joinpath("manifests", DEFAULT_MANIFEST).read_text()
        src = f"etp_rl/data/manifests/{DEFAULT_MANIFEST}"
    else:
        text, src = Path(path).read_text(), str(path)
    try:
        m = json.loads(text)
        manifest = Manifest(name=m["name"], groups=m["groups"], files=m["files"])
        for row in manifest.files:
            if row["group"] not in manifest.groups or len(row["sha256"]) != 64:
                raise ValueError(f"bad row {row}")
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{src}: not a valid data manifest ({err!r})") from err
    return manifest


def _sha256(f: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(f, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


@dataclass
class VerifyReport:
    """Outcome per expected file. ``altered`` holds (path, reason)."""

    root: Path
    manifest: Manifest
    ok: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    altered: list[tuple[str, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.missing and not self.altered

    def group_of(self, path: str) -> str:
        return next(r["group"] for r in self.manifest.files if r["path"] == path)


def verify(
    root: str | Path | None = None, manifest: Manifest | None = None, *, quick: bool = False,
    groups: list[str] | None = None,
) -> VerifyReport:
    """Check every manifest file under ``root`` (default ``etp_rl.paths.data_root()``).

    ``quick`` compares sizes only (no hashing); ``groups`` restricts the check to some manifest groups.
    """
    manifest = manifest or load_manifest()
    root = Path(root if root is not None else data_root())
    if groups:
        unknown = set(groups) - set(manifest.groups)
        if unknown:
            raise ValueError(f"unknown group(s) {sorted(unknown)}; the manifest has {sorted(manifest.groups)}")
    rep = VerifyReport(root=root, manifest=manifest)
    for row in manifest.files:
        if groups and row["group"] not in groups:
            continue
        f = root / row["path"]
        if not f.is_file():
            rep.missing.append(row["path"])
            continue
        size = f.stat().st_size
        if size != row["size"]:
            rep.altered.append((row["path"], f"size {size} B, expected {row['size']} B"))
        elif not quick and (h := _sha256(f)) != row["sha256"]:
            rep.altered.append((row["path"], f"sha256 {h[:12]}..., expected {row['sha256'][:12]}..."))
        else:
            rep.ok.append(row["path"])
    return rep


def format_report(rep: VerifyReport) -> str:
    """Human-readable report: counts, then missing / altered files grouped with where to get each group."""
    lines = [f"data root: {rep.root}" + ("" if rep.root.is_dir() else "  (does not exist)"),
             (f"manifest '{rep.manifest.name}': {len(rep.ok)} ok, {len(rep.missing)} missing, "
              f"{len(rep.altered)} altered")]
    bad: dict[str, list[str]] = {}
    for p in rep.missing:
        bad.setdefault(rep.group_of(p), []).append(f"  MISSING  {p}")
    for p, why in rep.altered:
        bad.setdefault(rep.group_of(p), []).append(f"  ALTERED  {p}: {why}")
    for g, rows in bad.items():
        info = rep.manifest.groups[g]
        lines.append(f"\n[{g}] {info['description']}")
        lines += rows[:8] + ([f"  ... and {len(rows) - 8} more"] if len(rows) > 8 else [])
        lines.append(f"  official source: {info['official']}")
        lines.append(f"  copy used here:  {info['copied_from']}")
        lines.append(f"  licence:         {info['license']}")
    if rep.passed:
        lines.append("all expected files are present and intact")
    else:
        lines.append(f"\nput the files under the data root (set ${DATA_ROOT_ENV} to use another folder) and rerun")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m etp_rl.data.verify", description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, default=None, help=f"data root (default ${DATA_ROOT_ENV} or the checkout's sibling shared/data folder, see etp_rl.paths)")
    p.add_argument("--manifest", type=Path, default=None, help="manifest JSON (default: the packaged one)")
    p.add_argument("--quick", action="store_true", help="compare file sizes only, no sha256")
    p.add_argument("--group", action="append", default=None, help="check only this group (repeatable)")
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    a = p.parse_args(argv)
    rep = verify(a.root, load_manifest(a.manifest), quick=a.quick, groups=a.group)
    if a.json:
        out = {"root": str(rep.root), "ok": len(rep.ok), "missing": rep.missing,
               "altered": [{"path": x, "reason": r} for x, r in rep.altered], "passed": rep.passed}
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
    else:
        sys.stdout.write(format_report(rep) + "\n")
    return 0 if rep.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
