"""tiny/tiny_minilm/base/paper YAML configs build, and their parameter counts (paper anchor 204.6M, issue 5)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

import etp_rl
from etp_rl.models import PARTS, ETPPlanner, PlannerConfig

CONF = Path(etp_rl.__file__).parent / "conf" / "model"


def _count(name: str) -> tuple[PlannerConfig, dict[str, int]]:
    cfg = PlannerConfig.from_dict(OmegaConf.to_container(OmegaConf.load(CONF / f"{name}.yaml")))
    assert name not in ("base", "tiny_minilm") or cfg.pretrained_text == "minilm"
    cfg.pretrained_text = None  # counting only (meta tensors)
    with torch.device("meta"):
        p = ETPPlanner(cfg)
    counts = {part: sum(q.numel() for q in getattr(p, a).parameters()) for part, a in PARTS.items()}
    return cfg, counts


@pytest.mark.parametrize("name", ["tiny", "tiny_minilm", "base", "paper"])
def test_param_counts(name):
    cfg, counts = _count(name)
    total = sum(counts.values())
    nav = total - counts["mlm_head"]
    print(f"\n{name}: total {total / 1e6:.2f}M, navigation (no MLM head) {nav / 1e6:.2f}M, "
          + ", ".join(f"{k} {v / 1e6:.2f}M" for k, v in counts.items()))
    assert cfg.name == name
    if name == "paper":
        assert (cfg.hidden_size, cfg.num_text_layers, cfg.num_pano_layers, cfg.num_dpft_layers, cfg.num_heads) == (
            768, 12, 2, 4, 12)
        assert abs(nav / 1e6 - 204.6) < 0.05  # issue anchor (bert vocab, reference CLIP-512 / depth-128 inputs)
        assert abs(counts["dpft"] / 1e6 - 75.7) < 0.1  # docs/reference.md §8.3: the 4 DPFT layers ≈ 75M
        trainable = counts["dpft"] + counts["refine"] + counts["sap_head"]
        assert 80 < trainable / 1e6 < 82  # docs/reference.md §8.3: ≈ 81M trainable in RFT
    if name == "base":
        assert (cfg.hidden_size, cfg.num_text_layers) == (384, 6)  # all-MiniLM-L6-v2 shape
    if name == "tiny_minilm":  # the tiny planner around the base planner's text encoder
        base_cfg, base = _count("base")
        tiny_cfg, tiny = _count("tiny")
        assert (cfg.text_width, cfg.num_text_layers, cfg.hidden_size) == (384, 6, 64)
        width_map = 384 * 64 + 64 + 2 * 64 + 64  # Linear + LN + the view-type row
        assert counts["text"] == base["text"] + width_map
        assert counts["pano"] + counts["dpft"] + counts["refine"] == tiny["pano"] + tiny["dpft"] + tiny["refine"]


if __name__ == "__main__":
    pytest.main([__file__, "-s"])
