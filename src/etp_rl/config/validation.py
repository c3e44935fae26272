"""Check a composed config before any expensive work: every key's type and allowed range, named in the error.

The typed schemas (``RunConfig`` for the root keys, the stage dataclasses for their groups) give the types;
``RULES`` gives the ranges. ``check_config(cfg)`` checks the root keys, ``env`` and the groups the stage uses,
and raises one ``ConfigError`` listing every bad key as ``key=value: must be <allowed>``.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Mapping
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import ValidationError

from .run import RunConfig

__all__ = ["ConfigError", "RULES", "check_config"]

Rule = Callable[[Any], "str | None"]  # value -> None if allowed, else what is allowed


class ConfigError(ValueError):
    """A config key has a value of the wrong type or outside its allowed range."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def integer(lo: int) -> Rule:
    return lambda v: None if _is_int(v) and v >= lo else f"an integer >= {lo}"


def count_or_all(v: Any) -> str | None:
    return None if _is_int(v) and (v == -1 or v >= 1) else "an integer >= 1, or -1 for all"


def number(lo: float, hi: float = float("inf"), *, lo_open: bool = False, hi_open: bool = False) -> Rule:
    def check(v: Any) -> str | None:
        ok = _is_num(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
        if ok:
            return None
        left, right = ("(" if lo_open else "["), (")" if hi_open else "]")
        return f"a number in {left}{lo}, {hi}{right}"

    return check


def one_of(*choices: str) -> Rule:
    return lambda v: None if v in choices else "one of " + " | ".join(choices)


def optional(rule: Rule) -> Rule:
    return lambda v: None if v is None else (None if rule(v) is None else f"null or {rule(v)}")


def text(v: Any) -> str | None:
    return None if isinstance(v, str) and v.strip() else "a non-empty string"


def boolean(v: Any) -> str | None:
    return None if isinstance(v, bool) else "true or false"


SELECT_TERMS = ("sr", "spl", "ndtw", "sdtw", "osr", "success", "oracle_success")


def select_metric(v: Any) -> str | None:
    ok = isinstance(v, str) and v and (v == "last" or all(t in SELECT_TERMS for t in v.split("+")))
    return None if ok else "last, or metric names joined by '+', each one of " + " | ".join(SELECT_TERMS)


def betas(v: Any) -> str | None:
    ok = isinstance(v, (list, tuple, ListConfig)) and len(v) == 2 and all(_is_num(b) and 0 <= b < 1 for b in v)
    return None if ok else "two numbers in [0, 1)"


def nonempty_list(v: Any) -> str | None:
    return None if isinstance(v, (list, tuple, ListConfig)) and len(v) > 0 else "a non-empty list"


def stage_list(v: Any) -> str | None:
    ok = isinstance(v, (list, tuple, ListConfig)) and len(v) > 0 and all(s in ("pretrain", "sft", "rft") for s in v)
    return None if ok else "a non-empty list of pretrain | sft | rft"


SUBSET = one_of("all", "sft", "rft")
TRACKERS = ("csv", "tensorboard", "wandb", "mlflow")  # runtime.trackers.TRACKERS


def device(v: Any) -> str | None:
    ok = isinstance(v, str) and re.fullmatch(r"auto|cpu|cuda(:\d+)?", v.strip().lower()) is not None
    return None if ok else "auto | cpu | cuda | cuda:N"


def trackers(v: Any) -> str | None:
    ok = isinstance(v, (list, tuple, ListConfig)) and all(t in TRACKERS for t in v)
    return None if ok else "a list of any of " + " | ".join(TRACKERS)

OPTIM: dict[str, Rule] = {
    "lr": number(0, lo_open=True), "weight_decay": number(0), "betas": betas, "warmup_steps": integer(0),
    "decay": one_of("linear", "cosine", "constant"), "min_lr_ratio": number(0, 1),
    "max_grad_norm": optional(number(0, lo_open=True)), "fused": boolean,
}

SOURCE: dict[str, Rule] = {
    "name": text, "task_id": lambda v: None if _is_int(v) and v in (1, 2, 3) else "1, 2 or 3",
    "weight": number(0, lo_open=True), "path": optional(text), "max_episodes": count_or_all,
}

RULES: dict[str, Mapping[str, Any]] = {
    "root": {"seed": integer(0), "resume": boolean, "num_threads": optional(integer(1)),
             "keep_checkpoints": integer(1), "init_from": optional(text), "device": device, "logger": trackers},
    "env": {"num_envs": integer(1), "max_steps": integer(1), "group_size": integer(1)},
    "pretrain": {
        "num_steps": integer(1), "batch_size": integer(1), "sap_weight": number(0), "mlm_weight": number(0),
        "mask_prob": number(0, 1, lo_open=True, hi_open=True), "stop_prob": number(0, 1),
        "sources": nonempty_list, "val_split": text, "report_split": optional(text), "report_samples": count_or_all,
        "val_every": integer(1), "val_samples": count_or_all, "num_collect_episodes": count_or_all, "optim": OPTIM,
    },
    "sft": {
        "num_iters": integer(1), "num_envs": integer(1), "teacher_initial": number(0, 1),
        "teacher_decay_interval": integer(1), "teacher_floor": number(0, 1), "teacher_min": number(0, 1),
        "student_action": one_of("sample", "argmax"), "num_collectors": integer(1), "train_subset": SUBSET,
        "collector": one_of("local", "ray"),
        "eval_every": integer(1), "eval_split": text, "eval_episodes": count_or_all, "select_metric": select_metric,
        "optim": OPTIM,
    },
    "rft": {
        "num_iters": integer(1), "group_size": integer(1), "num_groups": integer(1), "update_epochs": integer(1),
        "temperature": number(0, lo_open=True), "temperature_end": optional(number(0, lo_open=True)),
        "dropout_in_sampling": boolean, "dropout_in_frozen": boolean,
        "trainable": nonempty_list, "rollout_grad_reduce": one_of("sum", "mean"), "train_subset": SUBSET,
        "joint_update": boolean,
        "eval_every": integer(1), "eval_split": text, "eval_episodes": count_or_all, "select_metric": select_metric,
        "loss": {"clip_epsilon": number(0, lo_open=True), "clip_epsilon_high": optional(number(0, lo_open=True)),
                 "kl_to_ref_coeff": number(0), "kl_estimator": one_of("k3_taken", "exact"),
                 "aggregation": one_of("step_then_time", "step_mean", "trajectory_mean"),
                 "entropy_coeff": number(0)},
        "advantage": {"scale_rewards": one_of("group", "batch", "none"), "drop_zero_std_groups": boolean,
                      "unbiased_std": boolean, "eps": number(0, lo_open=True)},
        "optim": OPTIM,
    },
    "eval": {"split": text, "num_episodes": count_or_all, "num_envs": integer(1), "num_pictures": integer(0),
             "shuffle_instructions": boolean, "policy": one_of("planner", "expert", "stop", "random", "forward")},
    "pipeline": {"stages": stage_list, "eval_episodes": count_or_all},
}

STAGE_GROUPS = {"pretrain": ("pretrain",), "sft": ("sft",), "rft": ("rft",), "eval": ("eval",)}


def _allowed(rule: Rule) -> str:
    """What ``rule`` allows, in words (every rule rejects a bare ``object()``)."""
    return rule(object()) or "valid"


def _typed_root(cfg: DictConfig) -> tuple[dict[str, Any], list[str]]:
    """The root keys merged onto ``RunConfig`` (``resume=maybe`` or ``seed=abc`` fail here, by key)."""
    names = [f.name for f in dataclasses.fields(RunConfig)]
    typed = OmegaConf.structured(RunConfig)
    errors = []
    for k in names:
        if k not in cfg:
            continue
        try:
            typed[k] = cfg[k]
        except ValidationError:
            errors.append(f"{k}={cfg[k]!r}: must be {_allowed(RULES['root'][k])}")
    return {k: typed[k] for k in names}, errors


def _check(node: Any, rules: Mapping[str, Any], prefix: str, errors: list[str]) -> None:
    for key, rule in rules.items():
        if node is None or key not in node:
            continue
        value = node[key]
        if isinstance(rule, Mapping):
            _check(value, rule, f"{prefix}{key}.", errors)
            continue
        if isinstance(value, (DictConfig, ListConfig)):
            value = OmegaConf.to_container(value, resolve=True)
        problem = rule(value)
        if problem is not None:
            errors.append(f"{prefix}{key}={value!r}: must be {problem}")


def check_config(cfg: DictConfig) -> None:
    """Raise ``ConfigError`` naming every key of the root, ``env`` and the stage's groups that is out of range."""
    root, errors = _typed_root(cfg)
    _check(root, RULES["root"], "", errors)
    _check(cfg.get("env"), RULES["env"], "env.", errors)
    stage = cfg.stage.name if "stage" in cfg else None
    if stage == "pipeline":
        groups = ("pipeline", *[s for s in cfg.pipeline.stages if s in RULES], "eval")
    else:
        groups = STAGE_GROUPS.get(stage, ())
    for g in groups:
        _check(cfg.get(g), RULES[g], f"{g}.", errors)
        if g == "pretrain" and cfg.pretrain.get("sources"):
            for i, src in enumerate(cfg.pretrain.sources):
                _check(src, SOURCE, f"pretrain.sources[{i}].", errors)
    if "rft" in groups and cfg.rft.get("joint_update") and cfg.rft.loss.get("aggregation") != "trajectory_mean":
        errors.append(f"rft.joint_update=true with rft.loss.aggregation={cfg.rft.loss.aggregation!r}: one loss over "
                      "the whole batch equals the per-rollout losses only with trajectory_mean")
    if stage == "eval" and cfg.eval.get("policy") == "planner" and not root["init_from"]:
        errors.append("init_from=None: stage=eval with eval.policy=planner needs init_from=<checkpoint file or "
                      "run folder> (or a baseline eval.policy: expert | stop | random | forward)")
    if errors:
        raise ConfigError("invalid config:\n  " + "\n  ".join(errors))
