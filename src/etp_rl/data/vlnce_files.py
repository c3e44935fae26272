"""Readers and writers for R2R-CE / RxR-CE episode files and ``*_gt.json.gz`` files.

Schema: ``docs/conventions.md`` §1.2 (episodes), §1.3 (ground truth), §1.6 (RxR-CE). Files are gzip JSON
(a plain ``.json`` name is read and written uncompressed). Every reader validates the whole file and either
returns every record or raises :class:`EpisodeFormatError` naming the file, the episode id and the field; nothing
is half-loaded. Writers validate what they write with the same rules, so ``load(save(x)) == x`` exactly.

Conventions kept from the files:

* ``episode_id`` / ``trajectory_id`` keep their JSON type (int in R2R-CE, str in RxR-CE). The GT files and
  predictions key episodes by ``str(episode_id)``.
* ``VLNEpisode.task_id`` is ours, not part of the format. A ``task_id`` other than 1 is written as
  ``info["task_id"]`` (``info`` is a free dict in Habitat's loader, so the file stays loadable there); a missing
  key reads as 1. An ``info`` holding only ``task_id`` reads back as ``info=None``.
* Unknown instruction keys (RxR's ``annotator_id``, ``edit_distance``, ``timed_instruction``, ...) go to
  ``Instruction.extra``; unknown top-level episode keys (e.g. ``split``) to ``VLNEpisode.extra``.

What must be there: at least one episode per file; a non-empty ``scene_id`` and ``instruction_text``; at least
one goal per episode, each with a radius ``>= 0`` (or null); a ``reference_path`` of at least one point where
present. Only the benchmark test splits (:data:`GOALLESS_SPLITS`: R2R-CE ``test``, RxR-CE ``test_challenge``)
ship episodes without ``goals`` / ``reference_path`` / ``info``; a file read as one of them may omit the goals
(``require_goals`` overrides the rule either way). An empty ``goals`` list is an error in every split.
"""

from __future__ import annotations

import gzip
import json
import logging
import math
import os
import tempfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from etp_rl.data.episode import Goal, GTTrajectory, Instruction, VLNEpisode
from etp_rl.data.errors import EpisodeFormatError, UnknownSplitError

__all__ = [
    "GOALLESS_SPLITS",
    "KNOWN_SPLITS",
    "R2R_CE_DIRNAME",
    "TASK_ID_INFO_KEY",
    "EpisodeFile",
    "episode_from_json",
    "episode_to_json",
    "load_episodes",
    "load_gt",
    "load_split",
    "save_episodes",
    "save_gt",
]

log = logging.getLogger(__name__)

#: Benchmark split names (docs/conventions.md §1.4, §1.6). The house world uses train / val_seen / val_unseen / test.
KNOWN_SPLITS: dict[str, tuple[str, ...]] = {
    "r2r_ce": ("train", "val_seen", "val_unseen", "test", "joint_train_envdrop"),
    "rxr_ce": ("train", "val_seen", "val_unseen", "test_challenge"),
}
_ALL_SPLITS = frozenset(s for v in KNOWN_SPLITS.values() for s in v)
#: Benchmark splits whose episodes have no goals (hidden for the leaderboard): goals may be absent there only.
GOALLESS_SPLITS = frozenset(("test", "test_challenge"))
R2R_CE_DIRNAME = "R2R_VLNCE_v1-3_preprocessed"
TASK_ID_INFO_KEY = "task_id"
VALID_TASK_IDS = (1, 2, 3)
QUAT_NORM_TOL = 1e-3  # |‖q‖ − 1| allowed; the real R2R-CE files deviate by ≤ 1.2e-16
_REQUIRED_EPISODE_KEYS = ("episode_id", "trajectory_id", "scene_id", "start_position", "start_rotation", "instruction")
_OPTIONAL_EPISODE_KEYS = ("info", "goals", "reference_path")
_GT_KEYS = frozenset(("locations", "actions", "forward_steps"))
_MAX_ACTION = 5  # STOP, FORWARD, LEFT, RIGHT, LOOK_UP, LOOK_DOWN


@dataclass
class EpisodeFile:
    """The content of one episode file (optionally with its GT file, as :func:`load_split` returns it).

    Attributes:
        episodes: every episode, in file order.
        instruction_vocab: the file's ``instruction_vocab`` object as stored (``None`` where absent, e.g. RxR-CE).
        path: the file read (``None`` for in-memory data).
        split: the split name, where known.
        gt: ``str(episode_id)`` → :class:`GTTrajectory`, where a GT file was loaded.
    """

    episodes: list[VLNEpisode]
    instruction_vocab: dict[str, Any] | None = None
    path: Path | None = None
    split: str | None = None
    gt: dict[str, GTTrajectory] | None = None

    def __len__(self) -> int:
        return len(self.episodes)

    def by_id(self) -> dict[str, VLNEpisode]:
        """Episodes keyed by ``str(episode_id)`` (the key of GT files and predictions)."""
        return {str(e.episode_id): e for e in self.episodes}


# ----------------------------------------------------------------------------------------------------------------
# validation helpers


class _Ctx:
    """Where we are (file, episode id), to build errors."""

    __slots__ = ("eid", "file")

    def __init__(self, file: str | Path | None, eid: int | str | None = None) -> None:
        self.file, self.eid = file, eid

    def err(self, field: str | None, reason: str) -> EpisodeFormatError:
        return EpisodeFormatError(reason, file=self.file, episode_id=self.eid, field=field)


def _tname(v: Any) -> str:
    return type(v).__name__


def _num(ctx: _Ctx, v: Any, field: str) -> float:
    if type(v) is float:
        if not math.isfinite(v):
            raise ctx.err(field, f"not a finite number ({v})")
        return v
    if type(v) is int:
        return float(v)
    raise ctx.err(field, f"expected a number, got {_tname(v)} {v!r:.60}")


def _int(ctx: _Ctx, v: Any, field: str) -> int:
    if type(v) is not int:
        raise ctx.err(field, f"expected an int, got {_tname(v)} {v!r:.60}")
    return v


def _str(ctx: _Ctx, v: Any, field: str) -> str:
    if type(v) is not str:
        raise ctx.err(field, f"expected a string, got {_tname(v)} {v!r:.60}")
    return v


def _id(ctx: _Ctx, v: Any, field: str) -> int | str:
    if type(v) not in (int, str):
        raise ctx.err(field, f"expected an int or a string, got {_tname(v)} {v!r:.60}")
    return v


def _dict(ctx: _Ctx, v: Any, field: str) -> dict:
    if type(v) is not dict:
        raise ctx.err(field, f"expected an object, got {_tname(v)}")
    return v


def _list(ctx: _Ctx, v: Any, field: str) -> list:
    if type(v) is not list:
        raise ctx.err(field, f"expected a list, got {_tname(v)}")
    return v


def _vec(ctx: _Ctx, v: Any, n: int, field: str) -> tuple[float, ...]:
    _list(ctx, v, field)
    if len(v) != n:
        raise ctx.err(field, f"expected {n} numbers, got {len(v)}")
    return tuple(_num(ctx, x, f"{field}[{i}]") for i, x in enumerate(v))


def _points(ctx: _Ctx, v: Any, field: str) -> tuple[tuple[float, float, float], ...]:
    _list(ctx, v, field)
    return tuple(_vec(ctx, p, 3, f"{field}[{i}]") for i, p in enumerate(v))  # type: ignore[misc]


# ----------------------------------------------------------------------------------------------------------------
# episode <-> JSON


def _parse_instruction(ctx: _Ctx, raw: Any) -> Instruction:
    _dict(ctx, raw, "instruction")
    if "instruction_text" not in raw:
        raise ctx.err("instruction.instruction_text", "missing field")
    text = _str(ctx, raw["instruction_text"], "instruction.instruction_text")
    if not text.strip():
        raise ctx.err("instruction.instruction_text", "empty instruction")
    tokens = raw.get("instruction_tokens")
    if tokens is not None:
        _list(ctx, tokens, "instruction.instruction_tokens")
        if not all(type(t) is int for t in tokens):
            i = next(i for i, t in enumerate(tokens) if type(t) is not int)
            _int(ctx, tokens[i], f"instruction.instruction_tokens[{i}]")
        tokens = tuple(tokens)
    iid = raw.get("instruction_id")
    if iid is not None:
        _id(ctx, iid, "instruction.instruction_id")
    lang = raw.get("language")
    if lang is not None:
        _str(ctx, lang, "instruction.language")
    extra = {k: v for k, v in raw.items() if k not in _INSTRUCTION_KEYS}
    return Instruction(text, tokens, iid, lang, extra)


_INSTRUCTION_KEYS = frozenset(("instruction_text", "instruction_tokens", "instruction_id", "language"))


def _parse_goals(ctx: _Ctx, raw: Any) -> tuple[Goal, ...]:
    _list(ctx, raw, "goals")
    if not raw:
        raise ctx.err("goals", "empty list (an episode needs at least one goal)")
    goals = []
    for i, g in enumerate(raw):
        f = f"goals[{i}]"
        _dict(ctx, g, f)
        unknown = set(g) - {"position", "radius"}
        if unknown:
            raise ctx.err(f, f"unknown keys {sorted(unknown)} (a goal has only 'position' and 'radius')")
        if "position" not in g:
            raise ctx.err(f"{f}.position", "missing field")
        pos = _vec(ctx, g["position"], 3, f"{f}.position")
        r = g.get("radius")
        radius = None if r is None else _num(ctx, r, f"{f}.radius")
        if radius is not None and radius < 0:
            raise ctx.err(f"{f}.radius", f"negative radius ({radius})")
        goals.append(Goal(pos, radius))  # type: ignore[arg-type]
    return tuple(goals)


def episode_from_json(
    raw: Any, *, file: str | Path | None = None, index: int | None = None, require_goals: bool = True
) -> VLNEpisode:
    """Parse and validate one episode object of an R2R-CE / RxR-CE file.

    Args:
        raw: the decoded JSON object.

    Keyword Args:
        file: named in errors.
        index: position in the file, named in errors when the episode id itself is unreadable.
        require_goals: a missing ``goals`` field is an error (False only for the test splits' episodes).

    Raises:
        EpisodeFormatError: naming the file, the episode id and the field.
    """
    ctx = _Ctx(file, f"<#{index}>" if index is not None else None)
    _dict(ctx, raw, "episode")
    if "episode_id" in raw:
        ctx.eid = _id(ctx, raw["episode_id"], "episode_id")
    for k in _REQUIRED_EPISODE_KEYS:
        if k not in raw:
            raise ctx.err(k, "missing field")
    eid = ctx.eid
    tid = _id(ctx, raw["trajectory_id"], "trajectory_id")
    scene = _str(ctx, raw["scene_id"], "scene_id")
    if not scene.strip():
        raise ctx.err("scene_id", "empty scene id")
    pos = _vec(ctx, raw["start_position"], 3, "start_position")
    rot = _vec(ctx, raw["start_rotation"], 4, "start_rotation")
    norm = math.sqrt(sum(x * x for x in rot))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ctx.err("start_rotation", f"not a unit quaternion (norm {norm:.6g}, tolerance {QUAT_NORM_TOL})")
    instruction = _parse_instruction(ctx, raw["instruction"])

    info = raw.get("info")
    task_id = 1
    if info is not None:
        _dict(ctx, info, "info")
        if "geodesic_distance" in info:
            gd = _num(ctx, info["geodesic_distance"], "info.geodesic_distance")
            if gd < 0:
                raise ctx.err("info.geodesic_distance", f"negative distance ({gd})")
        if TASK_ID_INFO_KEY in info:
            task_id = _int(ctx, info[TASK_ID_INFO_KEY], f"info.{TASK_ID_INFO_KEY}")
            if task_id not in VALID_TASK_IDS:
                raise ctx.err(f"info.{TASK_ID_INFO_KEY}", f"expected one of {VALID_TASK_IDS}, got {task_id}")
            info = {k: v for k, v in info.items() if k != TASK_ID_INFO_KEY} or None
    goals = raw.get("goals")
    if goals is None and require_goals:
        raise ctx.err("goals", "missing field (only the test splits' episodes may have no goals)")
    goals = None if goals is None else _parse_goals(ctx, goals)
    ref = raw.get("reference_path")
    ref = None if ref is None else _points(ctx, ref, "reference_path")
    if ref is not None and not ref:
        raise ctx.err("reference_path", "empty list (at least the start point is expected)")
    extra = {k: v for k, v in raw.items() if k not in _ALL_EPISODE_KEYS}
    return VLNEpisode(
        episode_id=eid,  # type: ignore[arg-type]
        trajectory_id=tid,
        scene_id=scene,
        start_position=pos,  # type: ignore[arg-type]
        start_rotation=rot,  # type: ignore[arg-type]
        instruction=instruction,
        goals=goals,
        reference_path=ref,
        info=info,
        task_id=task_id,
        extra=extra,
    )


_ALL_EPISODE_KEYS = frozenset(_REQUIRED_EPISODE_KEYS + _OPTIONAL_EPISODE_KEYS)


def episode_to_json(ep: VLNEpisode) -> dict[str, Any]:
    """The JSON object of one episode, fields in the R2R-CE file order; ``None`` fields are omitted."""
    out: dict[str, Any] = {
        "episode_id": ep.episode_id,
        "trajectory_id": ep.trajectory_id,
        "scene_id": ep.scene_id,
        "start_position": list(ep.start_position),
        "start_rotation": list(ep.start_rotation),
    }
    info = ep.info
    if ep.task_id != 1:
        info = {**(info or {}), TASK_ID_INFO_KEY: ep.task_id}
    elif info is not None and TASK_ID_INFO_KEY in info:
        raise EpisodeFormatError(
            f"info[{TASK_ID_INFO_KEY!r}] is reserved for VLNEpisode.task_id; set task_id instead",
            episode_id=ep.episode_id,
            field=f"info.{TASK_ID_INFO_KEY}",
        )
    if info is not None:
        out["info"] = info
    if ep.goals is not None:
        out["goals"] = [{"position": list(g.position), "radius": g.radius} for g in ep.goals]
    ins = ep.instruction
    instr: dict[str, Any] = {}
    if ins.instruction_id is not None:
        instr["instruction_id"] = ins.instruction_id
    if ins.language is not None:
        instr["language"] = ins.language
    instr["instruction_text"] = ins.instruction_text
    if ins.instruction_tokens is not None:
        instr["instruction_tokens"] = list(ins.instruction_tokens)
    clash = set(ins.extra) & _INSTRUCTION_KEYS
    if clash:
        raise EpisodeFormatError(
            f"Instruction.extra holds reserved keys {sorted(clash)}", episode_id=ep.episode_id, field="instruction"
        )
    instr.update(ins.extra)
    out["instruction"] = instr
    if ep.reference_path is not None:
        out["reference_path"] = [list(p) for p in ep.reference_path]
    clash = set(ep.extra) & _ALL_EPISODE_KEYS
    if clash:
        raise EpisodeFormatError(
            f"VLNEpisode.extra holds reserved keys {sorted(clash)}", episode_id=ep.episode_id, field="extra"
        )
    out.update(ep.extra)
    return out


# ----------------------------------------------------------------------------------------------------------------
# file I/O


def _read_json(path: Path) -> Any:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as e:
        raise EpisodeFormatError(f"cannot read file ({e})", file=path) from e
    if path.name.endswith(".gz"):
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as e:
            raise EpisodeFormatError(f"not a valid gzip file, corrupt or truncated ({e})", file=path) from e
    try:
        return json.loads(data)
    except UnicodeDecodeError as e:
        raise EpisodeFormatError(f"not UTF-8 JSON ({e})", file=path) from e
    except json.JSONDecodeError as e:
        raise EpisodeFormatError(f"malformed or truncated JSON ({e})", file=path) from e


def _write_json(path: Path, obj: Any) -> None:
    """Atomic write (temp file + rename); gzip with mtime 0 so equal content gives equal bytes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        text = json.dumps(obj, allow_nan=False).encode()
    except ValueError as e:  # NaN/inf slipped into a free-form dict (info, extra)
        raise EpisodeFormatError(f"cannot write a non-finite number ({e})", file=path) from e
    if path.name.endswith(".gz"):
        text = gzip.compress(text, compresslevel=6, mtime=0)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _check_split(split: str | None, file: str | Path | None, known: Iterable[str] = _ALL_SPLITS) -> None:
    known = sorted(set(known))
    if split is not None and split not in known:
        raise UnknownSplitError(f"unknown split {split!r}; known splits: {', '.join(known)}", file=file)


def _goals_required(split: str | None, require_goals: bool | None) -> bool:
    return split not in GOALLESS_SPLITS if require_goals is None else require_goals


def _parse_episodes(raw: Any, path: Path | None, require_goals: bool) -> tuple[list[VLNEpisode], dict | None]:
    ctx = _Ctx(path)
    _dict(ctx, raw, "<top level>")
    unknown = set(raw) - {"episodes", "instruction_vocab"}
    if unknown:
        raise ctx.err("<top level>", f"unknown keys {sorted(unknown)} (expected 'episodes', 'instruction_vocab')")
    if "episodes" not in raw:
        raise ctx.err("episodes", "missing field")
    eps_raw = _list(ctx, raw["episodes"], "episodes")
    if not eps_raw:
        raise ctx.err("episodes", "empty list (a file holds at least one episode)")
    vocab = raw.get("instruction_vocab")
    if vocab is not None:
        _dict(ctx, vocab, "instruction_vocab")
    episodes = [episode_from_json(e, file=path, index=i, require_goals=require_goals) for i, e in enumerate(eps_raw)]
    seen: set[str] = set()
    for e in episodes:
        k = str(e.episode_id)
        if k in seen:
            raise EpisodeFormatError("duplicate episode id", file=path, episode_id=e.episode_id, field="episode_id")
        seen.add(k)
    return episodes, vocab


def load_episodes(path: str | Path, *, split: str | None = None, require_goals: bool | None = None) -> EpisodeFile:
    """Read and validate an R2R-CE / RxR-CE episode file (``{split}.json.gz``).

    Args:
        path: the file; ``.gz`` names are gunzipped.

    Keyword Args:
        split: the split the file holds, recorded in the result; must be a known split (:data:`KNOWN_SPLITS`).
        require_goals: every episode must have ``goals``; default: yes unless ``split`` is one of
            :data:`GOALLESS_SPLITS`.

    Returns:
        An :class:`EpisodeFile` with every episode (file order) and the ``instruction_vocab`` as stored.

    Raises:
        FileNotFoundError: no such file.
        EpisodeFormatError: malformed/truncated gzip or JSON, missing field, wrong type, non-finite number,
            non-unit quaternion, duplicate episode id, no episodes, an empty scene id or instruction, missing or
            empty goals, a negative goal radius, an empty reference path; :class:`UnknownSplitError` for an
            unknown ``split``.
    """
    path = Path(path)
    _check_split(split, path)
    episodes, vocab = _parse_episodes(_read_json(path), path, _goals_required(split, require_goals))
    log.debug("loaded %d episodes from %s", len(episodes), path)
    return EpisodeFile(episodes=episodes, instruction_vocab=vocab, path=path, split=split)


def save_episodes(
    path: str | Path,
    episodes: Iterable[VLNEpisode],
    instruction_vocab: Mapping[str, Any] | None = None,
    *,
    require_goals: bool = True,
) -> Path:
    """Write episodes as an R2R-CE / RxR-CE file (``{"episodes": [...], "instruction_vocab": {...}}``).

    The output is validated with the reader's rules before anything is written (a NaN position, a non-unit
    quaternion or duplicate ids raise and leave no file). ``instruction_vocab=None`` omits the key (RxR-CE style).
    ``require_goals=False`` writes a test-split style file (episodes without goals).

    Returns:
        The path written.
    """
    path = Path(path)
    eps = list(episodes)
    obj: dict[str, Any] = {"episodes": [episode_to_json(e) for e in eps]}
    if instruction_vocab is not None:
        obj["instruction_vocab"] = dict(instruction_vocab)
    _parse_episodes(obj, path, require_goals)  # same validation as the reader
    _write_json(path, obj)
    return path


def _parse_gt(raw: Any, path: Path | None, check_invariants: bool) -> dict[str, GTTrajectory]:
    ctx = _Ctx(path)
    _dict(ctx, raw, "<top level>")
    out: dict[str, GTTrajectory] = {}
    for key, v in raw.items():
        ctx.eid = key
        _dict(ctx, v, "<entry>")
        for k in _GT_KEYS:
            if k not in v:
                raise ctx.err(k, "missing field")
        unknown = set(v) - _GT_KEYS
        if unknown:
            raise ctx.err("<entry>", f"unknown keys {sorted(unknown)} (expected {sorted(_GT_KEYS)})")
        locs = _points(ctx, v["locations"], "locations")
        if not locs:
            raise ctx.err("locations", "empty list (at least the start location is expected)")
        actions = _list(ctx, v["actions"], "actions")
        for i, a in enumerate(actions):
            if type(a) is not int or not 0 <= a <= _MAX_ACTION:
                raise ctx.err(f"actions[{i}]", f"expected an action id in 0..{_MAX_ACTION}, got {a!r}")
        fs = _int(ctx, v["forward_steps"], "forward_steps")
        if check_invariants:
            n_fwd = actions.count(1)
            if fs != n_fwd:
                raise ctx.err("forward_steps", f"{fs} but actions hold {n_fwd} MOVE_FORWARD (pass check_invariants=False)")
            if len(locs) != fs + 1:
                raise ctx.err("locations", f"{len(locs)} locations, expected forward_steps + 1 = {fs + 1}")
        out[key] = GTTrajectory(actions=tuple(actions), forward_steps=fs, locations=locs)  # type: ignore[arg-type]
    return out


def load_gt(path: str | Path, *, check_invariants: bool = True) -> dict[str, GTTrajectory]:
    """Read and validate a ``{split}_gt.json.gz`` file: ``str(episode_id)`` → :class:`GTTrajectory` (docs/conventions.md §1.3).

    Keyword Args:
        check_invariants: also require ``forward_steps == actions.count(1)`` and
            ``len(locations) == forward_steps + 1`` (true for every entry of the real R2R-CE val files).

    Raises:
        FileNotFoundError: no such file.
        EpisodeFormatError: naming the file, the GT key and the field.
    """
    path = Path(path)
    return _parse_gt(_read_json(path), path, check_invariants)


def save_gt(path: str | Path, gt: Mapping[str, GTTrajectory]) -> Path:
    """Write a GT file ``{str(episode_id): {locations, actions, forward_steps}}``, validated like :func:`load_gt`."""
    path = Path(path)
    obj: dict[str, Any] = {}
    for k, g in gt.items():
        if type(k) is not str:
            raise EpisodeFormatError(f"GT keys must be str(episode_id), got {_tname(k)}", file=path, episode_id=k)
        obj[k] = {
            "locations": [list(p) for p in g.locations],
            "actions": list(g.actions),
            "forward_steps": g.forward_steps,
        }
    _parse_gt(obj, path, check_invariants=False)
    _write_json(path, obj)
    return path


def _split_dirs(base: Path, suffix: str) -> list[str]:
    if not base.is_dir():
        return []
    return sorted(d.name for d in base.iterdir() if (d / f"{d.name}{suffix}.json.gz").is_file())


def load_split(
    dataset_root: str | Path,
    split: str,
    *,
    role: str | None = None,
    dataset_dir: str = R2R_CE_DIRNAME,
    check_gt_coverage: bool = True,
    require_goals: bool | None = None,
) -> EpisodeFile:
    """Load one split of the VLN-CE layout: ``<root>/<dataset_dir>/{split}/{split}[_{role}].json.gz`` (+ GT).

    Args:
        dataset_root: the folder holding ``dataset_dir`` (e.g. ``data_root() / "r2r_ce"``), or the dataset
            folder itself (the one holding ``{split}/``).
        split: e.g. ``"val_unseen"``.

    Keyword Args:
        role: RxR-CE role (``"guide"`` / ``"follower"``): reads ``{split}_{role}.json.gz`` (docs/conventions.md §1.6).
        dataset_dir: the dataset folder name, default ``R2R_VLNCE_v1-3_preprocessed``.
        check_gt_coverage: where a GT file exists, require its keys to equal the episode ids (ETP builds its eval
            set from the GT keys, docs/conventions.md §1.3).
        require_goals: see :func:`load_episodes` (default: goals required outside :data:`GOALLESS_SPLITS`).

    Returns:
        An :class:`EpisodeFile` with ``split`` set and ``gt`` loaded from ``{stem}_gt.json.gz`` if that file exists
        (``None`` otherwise, e.g. R2R-CE train/test here).

    Raises:
        UnknownSplitError: ``split`` is neither a known benchmark split nor a folder on disk (lists both).
        FileNotFoundError: a known split whose file is absent (names the path and the splits present).
        EpisodeFormatError: bad content, or GT keys that do not match the episode ids.
    """
    root = Path(dataset_root)
    base = root / dataset_dir if (root / dataset_dir).is_dir() else root
    suffix = f"_{role}" if role else ""
    present = _split_dirs(base, suffix)
    if split not in _ALL_SPLITS and split not in present:
        raise UnknownSplitError(
            f"unknown split {split!r}; known splits: {', '.join(sorted(_ALL_SPLITS))}; "
            f"present under {base}: {', '.join(present) or 'none'}",
            file=base,
        )
    stem = f"{split}{suffix}"
    path = base / split / f"{stem}.json.gz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no episode file for split {split!r}; present: {', '.join(present) or 'none'}")
    ef = load_episodes(path, split=split if split in _ALL_SPLITS else None, require_goals=require_goals)
    ef.split = split
    gt_path = base / split / f"{stem}_gt.json.gz"
    if gt_path.is_file():
        ef.gt = load_gt(gt_path)
        if check_gt_coverage:
            ids = set(ef.by_id())
            missing = sorted(ids - set(ef.gt))
            if missing:
                raise EpisodeFormatError(
                    f"{len(missing)} episodes have no GT entry (first: {missing[:5]})", file=gt_path, episode_id=missing[0]
                )
            orphans = sorted(set(ef.gt) - ids)
            if orphans:
                raise EpisodeFormatError(
                    f"{len(orphans)} GT entries match no episode of {path.name} (first: {orphans[:5]})",
                    file=gt_path,
                    episode_id=orphans[0],
                )
    return ef
