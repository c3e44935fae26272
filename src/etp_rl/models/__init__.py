"""models layer (see docs/architecture.md §2, §5): the ETP-R1 planner, its precision wrapper (bf16, text cache) and its TorchRL
policy wrappers."""

from __future__ import annotations

from etp_rl.models.config import PlannerConfig
from etp_rl.models.planner import PARTS, TEXT_EMBEDS, ETPPlanner, make_planner
from etp_rl.models.precision import PrecisionPlanner, updated_by
from etp_rl.models.policy import (
    LOGITS_KEY,
    RFT_TRAINABLE,
    PlannerPolicy,
    freeze,
    make_actor,
    make_policy_module,
)
from etp_rl.models.text_encoder import (
    TextEncoder,
    load_pretrained_text_encoder,
    make_tokenizer,
    resolve_pretrained_path,
    tokenize,
)

__all__ = [
    "LOGITS_KEY",
    "PARTS",
    "RFT_TRAINABLE",
    "TEXT_EMBEDS",
    "ETPPlanner",
    "PlannerConfig",
    "PlannerPolicy",
    "PrecisionPlanner",
    "TextEncoder",
    "freeze",
    "load_pretrained_text_encoder",
    "make_actor",
    "make_planner",
    "make_policy_module",
    "make_tokenizer",
    "resolve_pretrained_path",
    "tokenize",
    "updated_by",
]
