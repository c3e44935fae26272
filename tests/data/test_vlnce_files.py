"""R2R-CE / RxR-CE episode and GT files: exact round trips and clear errors on bad input (no real data needed)."""

from __future__ import annotations

import copy
import gzip
import json
import math
from pathlib import Path

import pytest

from etp_rl.data import (
    EpisodeFile,
    EpisodeFormatError,
    Goal,
    GTTrajectory,
    Instruction,
    UnknownSplitError,
    VLNEpisode,
    episode_to_json,
    load_episodes,
    load_gt,
    load_split,
    save_episodes,
    save_gt,
)

Q90 = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))  # yaw 90°


def r2r_episode(eid: int = 1, task_id: int = 1) -> VLNEpisode:
    return VLNEpisode(
        episode_id=eid,
        trajectory_id=15,
        scene_id="mp3d/zsNo4HB9uLZ/zsNo4HB9uLZ.glb",
        start_position=(15.0686, 0.1716, -4.4848),
        start_rotation=Q90,
        instruction=Instruction("Exit the bedroom and turn left.", (816, 2202, 246, 0, 0)),
        goals=(Goal((13.0464, 0.1716, 1.8740), 3.0),),
        reference_path=((15.0686, 0.1716, -4.4848), (13.6494, 0.1716, -4.2417), (13.0464, 0.1716, 1.8740)),
        info={"geodesic_distance": 7.9608},
        task_id=task_id,
    )


def rxr_episode(eid: str = "7") -> VLNEpisode:
    return VLNEpisode(
        episode_id=eid,
        trajectory_id="4",
        scene_id="mp3d/SN83YJsR3w2/SN83YJsR3w2.glb",
        start_position=(1.0, 2.0, 3.0),
        start_rotation=(0.0, 0.0, 0.0, 1.0),
        instruction=Instruction(
            "You are facing a door.",
            None,
            instruction_id="7",
            language="en-IN",
            extra={
                "annotator_id": "95",
                "edit_distance": 0.07,
                "timed_instruction": [{"word": "You", "start_time": 0.1, "end_time": 0.3}, {"word": "are"}],
            },
        ),
        goals=(Goal((4.0, 2.0, 3.0), 3.0),),
        reference_path=((1.0, 2.0, 3.0), (4.0, 2.0, 3.0)),
        info={"role": "guide"},
        task_id=2,
        extra={"split": "val_unseen"},
    )


VOCAB = {"word_list": ["<pad>", "<unk>", "exit"], "num_vocab": 3, "PAD_INDEX": 0, "UNK_INDEX": 1}


def test_round_trip_r2r_and_rxr_exact(tmp_path: Path) -> None:
    eps = [r2r_episode(1), r2r_episode(2, task_id=3), rxr_episode("7")]
    p = save_episodes(tmp_path / "mix.json.gz", eps, VOCAB)
    ef = load_episodes(p, split="val_unseen")
    assert ef.episodes == eps
    assert ef.instruction_vocab == VOCAB and ef.split == "val_unseen" and ef.path == p
    assert [type(e.episode_id) for e in ef.episodes] == [int, int, str]
    assert [e.task_id for e in ef.episodes] == [1, 3, 2]
    assert ef.by_id()["7"].instruction.extra["timed_instruction"][1] == {"word": "are"}


def test_task_id_is_stored_in_info_only_when_not_1() -> None:
    assert "task_id" not in episode_to_json(r2r_episode(task_id=1))["info"]
    j = episode_to_json(r2r_episode(task_id=2))
    assert j["info"] == {"geodesic_distance": 7.9608, "task_id": 2}
    assert set(j) == {"episode_id", "trajectory_id", "scene_id", "start_position", "start_rotation", "info",
                      "goals", "instruction", "reference_path"}  # no key outside the R2R-CE schema


def test_info_only_task_id_reads_back_as_none(tmp_path: Path) -> None:
    ep = VLNEpisode(**{**r2r_episode().__dict__, "info": None, "task_id": 2})
    ef = load_episodes(save_episodes(tmp_path / "a.json.gz", [ep]))
    assert ef.episodes == [ep] and ef.instruction_vocab is None


def test_test_split_style_episode_without_goals(tmp_path: Path) -> None:
    ep = VLNEpisode(**{**r2r_episode().__dict__, "goals": None, "reference_path": None, "info": None})
    with pytest.raises(EpisodeFormatError, match="missing field"):
        save_episodes(tmp_path / "t.json.gz", [ep])  # goals are required unless asked otherwise
    p = save_episodes(tmp_path / "t.json.gz", [ep], require_goals=False)
    raw = json.loads(gzip.decompress(p.read_bytes()))
    assert set(raw["episodes"][0]) == {"episode_id", "trajectory_id", "scene_id", "start_position",
                                       "start_rotation", "instruction"}
    assert load_episodes(p, split="test").episodes == [ep]  # the test splits ship no goals
    assert load_episodes(p, split="test_challenge").episodes == [ep]
    assert load_episodes(p, require_goals=False).episodes == [ep]
    for split in (None, "val_unseen", "train"):
        with pytest.raises(EpisodeFormatError) as ei:
            load_episodes(p, split=split)
        assert (ei.value.file, ei.value.episode_id, ei.value.field) == (str(p), 1, "goals")


def test_writes_are_deterministic_and_plain_json_works(tmp_path: Path) -> None:
    eps = [r2r_episode(i) for i in range(3)]
    a = save_episodes(tmp_path / "a.json.gz", eps, VOCAB).read_bytes()
    b = save_episodes(tmp_path / "b.json.gz", eps, VOCAB).read_bytes()
    assert a == b
    assert load_episodes(save_episodes(tmp_path / "c.json", eps)).episodes == eps
    assert not list(tmp_path.glob(".*.tmp"))


# ---------------------------------------------------------------------------------------------------------------
# bad input


def _raw() -> dict:
    return {"episodes": [episode_to_json(r2r_episode(i)) for i in (1, 2, 3)], "instruction_vocab": VOCAB}


def _write_raw(path: Path, raw: dict) -> Path:
    path.write_bytes(gzip.compress(json.dumps(raw).encode()))  # json.dumps writes NaN/Infinity literals
    return path


def _set(raw: dict, i: int, keys: tuple, value) -> dict:
    raw = copy.deepcopy(raw)
    obj = raw["episodes"][i]
    for k in keys[:-1]:
        obj = obj[k]
    if value is _DEL:
        del obj[keys[-1]]
    else:
        obj[keys[-1]] = value
    return raw


_DEL = object()

BAD_CASES = [
    # (what, episode index, key path, value, expected episode id, expected field, text in the reason)
    ("missing field", 2, ("scene_id",), _DEL, 3, "scene_id", "missing"),
    ("missing instruction text", 1, ("instruction", "instruction_text"), _DEL, 2, "instruction.instruction_text",
     "missing"),
    ("wrong id type", 0, ("episode_id",), 1.5, "<#0>", "episode_id", "int or a string"),
    ("wrong position type", 1, ("start_position",), "0,0,0", 2, "start_position", "list"),
    ("short position", 1, ("start_position",), [0.0, 1.0], 2, "start_position", "3 numbers"),
    ("bool coordinate", 1, ("start_position", 0), True, 2, "start_position[0]", "number"),
    ("NaN position", 2, ("start_position", 1), math.nan, 3, "start_position[1]", "finite"),
    ("inf goal", 0, ("goals", 0, "position", 2), math.inf, 1, "goals[0].position[2]", "finite"),
    ("NaN reference point", 0, ("reference_path", 1, 0), math.nan, 1, "reference_path[1][0]", "finite"),
    ("non-unit quaternion", 1, ("start_rotation",), [0.0, 0.5, 0.0, 0.5], 2, "start_rotation", "unit quaternion"),
    ("token not int", 0, ("instruction", "instruction_tokens", 2), "x", 1, "instruction.instruction_tokens[2]",
     "int"),
    ("negative geodesic", 0, ("info", "geodesic_distance"), -1.0, 1, "info.geodesic_distance", "negative"),
    ("bad task id", 0, ("info", "task_id"), 9, 1, "info.task_id", "one of"),
    ("goal with unknown key", 0, ("goals", 0, "rotation"), [0, 0, 0, 1], 1, "goals[0]", "unknown keys"),
    ("duplicate id", 2, ("episode_id",), 1, 1, "episode_id", "duplicate"),
    # an episode without a goal, an instruction or a scene is not an episode
    ("missing goals", 1, ("goals",), _DEL, 2, "goals", "missing"),
    ("empty goals", 1, ("goals",), [], 2, "goals", "empty"),
    ("empty instruction text", 0, ("instruction", "instruction_text"), "", 1, "instruction.instruction_text",
     "empty"),
    ("blank instruction text", 0, ("instruction", "instruction_text"), "  \n", 1, "instruction.instruction_text",
     "empty"),
    ("empty scene id", 2, ("scene_id",), "", 3, "scene_id", "empty"),
    ("negative radius", 1, ("goals", 0, "radius"), -3.0, 2, "goals[0].radius", "negative"),
    ("empty reference path", 0, ("reference_path",), [], 1, "reference_path", "empty"),
]


@pytest.mark.parametrize("what,i,keys,value,eid,fld,text", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_episode_field_names_file_episode_field(tmp_path: Path, what, i, keys, value, eid, fld, text) -> None:
    p = _write_raw(tmp_path / "bad.json.gz", _set(_raw(), i, keys, value))
    with pytest.raises(EpisodeFormatError) as ei:
        load_episodes(p)
    e = ei.value
    assert (e.file, e.episode_id, e.field) == (str(p), eid, fld)
    assert text in e.reason
    assert str(p) in str(e) and repr(eid) in str(e) and repr(fld) in str(e)


def test_truncated_gzip(tmp_path: Path) -> None:
    good = save_episodes(tmp_path / "good.json.gz", [r2r_episode(i) for i in range(50)], VOCAB).read_bytes()
    p = tmp_path / "trunc.json.gz"
    p.write_bytes(good[: len(good) // 2])
    with pytest.raises(EpisodeFormatError, match="gzip") as ei:
        load_episodes(p)
    assert ei.value.file == str(p) and ei.value.episode_id is None


@pytest.mark.parametrize(
    "payload,match",
    [
        (b"not gzip at all", "gzip"),
        (gzip.compress(b'{"episodes": [{"episode_id": 1,'), "JSON"),
        (gzip.compress(b"\xff\xfe\x00garbage"), "UTF-8|JSON"),
        (gzip.compress(b"[1, 2]"), "object"),
        (gzip.compress(b'{"episodes": [], "extra": 1}'), "unknown keys"),
        (gzip.compress(b'{"instruction_vocab": {}}'), "missing"),
        (gzip.compress(b'{"episodes": [], "instruction_vocab": {}}'), "empty list"),
    ],
    ids=["not-gzip", "truncated-json", "not-utf8", "list-top", "unknown-top-key", "no-episodes", "empty-episodes"],
)
def test_malformed_files(tmp_path: Path, payload: bytes, match: str) -> None:
    p = tmp_path / "x.json.gz"
    p.write_bytes(payload)
    with pytest.raises(EpisodeFormatError, match=match) as ei:
        load_episodes(p)
    assert ei.value.file == str(p)


def test_unknown_split_lists_known(tmp_path: Path) -> None:
    p = save_episodes(tmp_path / "a.json.gz", [r2r_episode()])
    with pytest.raises(UnknownSplitError, match="val_unseen") as ei:
        load_episodes(p, split="val_unsen")
    assert isinstance(ei.value, EpisodeFormatError) and "'val_unsen'" in str(ei.value)


def test_missing_file_is_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_episodes(tmp_path / "nope.json.gz")


def test_save_validates_and_writes_nothing_on_error(tmp_path: Path) -> None:
    bad = VLNEpisode(**{**r2r_episode(2).__dict__, "start_position": (0.0, math.nan, 0.0)})
    with pytest.raises(EpisodeFormatError) as ei:
        save_episodes(tmp_path / "o.json.gz", [r2r_episode(1), bad])
    assert (ei.value.episode_id, ei.value.field) == (2, "start_position[1]")
    assert not (tmp_path / "o.json.gz").exists()
    with pytest.raises(EpisodeFormatError, match="duplicate"):
        save_episodes(tmp_path / "o.json.gz", [r2r_episode(1), r2r_episode(1)])
    reserved = VLNEpisode(**{**r2r_episode().__dict__, "info": {"task_id": 2}})
    with pytest.raises(EpisodeFormatError, match="reserved"):
        save_episodes(tmp_path / "o.json.gz", [reserved])
    with pytest.raises(EpisodeFormatError, match="non-finite"):
        save_episodes(tmp_path / "o.json.gz", [VLNEpisode(**{**r2r_episode().__dict__, "info": {"x": math.inf}})])
    with pytest.raises(EpisodeFormatError, match="empty list"):
        save_episodes(tmp_path / "o.json.gz", [])
    with pytest.raises(EpisodeFormatError, match="empty list") as ei:
        save_episodes(tmp_path / "o.json.gz", [VLNEpisode(**{**r2r_episode(4).__dict__, "goals": ()})])
    assert (ei.value.episode_id, ei.value.field) == (4, "goals")
    assert not (tmp_path / "o.json.gz").exists()


# ---------------------------------------------------------------------------------------------------------------
# GT files


def gt_entry(n_fwd: int = 3) -> GTTrajectory:
    actions = (2, 2) + (1,) * n_fwd + (3, 0)
    return GTTrajectory(actions, n_fwd, tuple((0.25 * i, 0.0, 0.0) for i in range(n_fwd + 1)))


def test_gt_round_trip(tmp_path: Path) -> None:
    gt = {"1": gt_entry(3), "2": gt_entry(0), "10": gt_entry(7)}
    assert load_gt(save_gt(tmp_path / "g_gt.json.gz", gt)) == gt


@pytest.mark.parametrize(
    "mutate,field,text",
    [
        (lambda v: v.pop("locations"), "locations", "missing"),
        (lambda v: v.__setitem__("forward_steps", 5), "forward_steps", "MOVE_FORWARD"),
        (lambda v: v["locations"].pop(), "locations", r"forward_steps \+ 1"),
        (lambda v: v["actions"].__setitem__(0, 9), "actions[0]", "action id"),
        (lambda v: v["locations"][1].__setitem__(2, math.nan), "locations[1][2]", "finite"),
        (lambda v: v.__setitem__("forward_steps", "3"), "forward_steps", "int"),
        (lambda v: v.__setitem__("extra", 1), "<entry>", "unknown keys"),
    ],
    ids=["missing", "fwd-count", "loc-count", "bad-action", "nan", "type", "unknown-key"],
)
def test_gt_errors(tmp_path: Path, mutate, field: str, text: str) -> None:
    raw = {"1": {"locations": [list(p) for p in gt_entry().locations], "actions": list(gt_entry().actions),
                 "forward_steps": 3}}
    raw["2"] = copy.deepcopy(raw["1"])
    mutate(raw["2"])
    p = _write_raw(tmp_path / "g_gt.json.gz", raw)
    with pytest.raises(EpisodeFormatError, match=text) as ei:
        load_gt(p)
    assert (ei.value.file, ei.value.episode_id, ei.value.field) == (str(p), "2", field)


def test_gt_invariants_can_be_disabled(tmp_path: Path) -> None:
    g = GTTrajectory((1, 1, 0), 1, ((0.0, 0.0, 0.0),))
    p = save_gt(tmp_path / "g_gt.json.gz", {"1": g})
    with pytest.raises(EpisodeFormatError):
        load_gt(p)
    assert load_gt(p, check_invariants=False) == {"1": g}


# ---------------------------------------------------------------------------------------------------------------
# VLN-CE layout


def _layout(root: Path) -> Path:
    base = root / "R2R_VLNCE_v1-3_preprocessed"
    save_episodes(base / "val_seen" / "val_seen.json.gz", [r2r_episode(1), r2r_episode(2)], VOCAB)
    save_gt(base / "val_seen" / "val_seen_gt.json.gz", {"1": gt_entry(), "2": gt_entry(1)})
    save_episodes(base / "test" / "test.json.gz", [r2r_episode(5)], VOCAB)
    return base


def test_load_split_layout(tmp_path: Path) -> None:
    base = _layout(tmp_path)
    for root in (tmp_path, base):  # the parent of the dataset folder, or the dataset folder itself
        ef = load_split(root, "val_seen")
        assert isinstance(ef, EpisodeFile) and ef.split == "val_seen" and len(ef) == 2
        assert ef.gt == {"1": gt_entry(), "2": gt_entry(1)}
    assert load_split(tmp_path, "test").gt is None


def test_load_split_requires_goals_outside_the_test_splits(tmp_path: Path) -> None:
    goalless = VLNEpisode(**{**r2r_episode(6).__dict__, "goals": None, "reference_path": None, "info": None})
    for split in ("test", "val_unseen"):
        save_episodes(tmp_path / split / f"{split}.json.gz", [goalless], VOCAB, require_goals=False)
    assert load_split(tmp_path, "test").episodes == [goalless]
    with pytest.raises(EpisodeFormatError, match="missing field") as ei:
        load_split(tmp_path, "val_unseen")
    assert (ei.value.file, ei.value.episode_id, ei.value.field) == (
        str(tmp_path / "val_unseen" / "val_unseen.json.gz"), 6, "goals")
    assert load_split(tmp_path, "val_unseen", require_goals=False).episodes == [goalless]


def test_load_split_errors(tmp_path: Path) -> None:
    base = _layout(tmp_path)
    with pytest.raises(UnknownSplitError) as ei:
        load_split(tmp_path, "valunseen")
    msg = str(ei.value)
    assert "'valunseen'" in msg and "val_unseen" in msg and "present under" in msg and "test, val_seen" in msg
    with pytest.raises(FileNotFoundError, match="val_unseen"):
        load_split(tmp_path, "val_unseen")
    save_gt(base / "val_seen" / "val_seen_gt.json.gz", {"1": gt_entry()})
    with pytest.raises(EpisodeFormatError, match="no GT entry") as ei2:
        load_split(tmp_path, "val_seen")
    assert ei2.value.episode_id == "2"
    assert len(load_split(tmp_path, "val_seen", check_gt_coverage=False).gt) == 1
    save_gt(base / "val_seen" / "val_seen_gt.json.gz", {"1": gt_entry(), "2": gt_entry(), "9": gt_entry()})
    with pytest.raises(EpisodeFormatError, match="match no episode"):
        load_split(tmp_path, "val_seen")


def test_load_split_rxr_role(tmp_path: Path) -> None:
    base = tmp_path / "RxR_VLNCE_v0"
    save_episodes(base / "val_unseen" / "val_unseen_guide.json.gz", [rxr_episode("7")])
    save_gt(base / "val_unseen" / "val_unseen_guide_gt.json.gz", {"7": gt_entry()})
    ef = load_split(tmp_path, "val_unseen", role="guide", dataset_dir="RxR_VLNCE_v0")
    assert ef.episodes == [rxr_episode("7")] and list(ef.gt) == ["7"] and ef.instruction_vocab is None


if __name__ == "__main__":
    pytest.main([__file__])
