"""``ETPPlanner``: ETP-R1's navigation network over the observation contract (docs/architecture.md §5, docs/reference.md §5).

Flow for a batch of observations (any batch shape; flattened to [B] inside):

1. text: trimmed to the batch's longest real length, duplicates removed (one encoding per distinct
   instruction: per trajectory in updates, per group in GRPO batches) -> ``[B,L',H]``; a caller may supply
   the encoding of the distinct instructions (``encode_keys``, e.g. the precision wrapper's cache). An
   optional ``("instruction","text_embeds")`` entry ``[B,L',H]`` (aligned with ``attention_mask[:, :L']``)
   bypasses the encoder.
2. panorama: only *real* visited panoramas are encoded (packed), visited feature = mean of its 12 view
   tokens, ghost feature = mean of the view tokens listed in ``ghost_obs``, STOP = zeros. With the optional
   ``("graph","node_uid")`` key and the panorama encoder in eval mode (no dropout: equal inputs give equal
   outputs), each distinct panorama is encoded once per call (in an update batch a node appears at every later
   step of its trajectory); a caller may supply how (``encode_panos``, e.g. the precision wrapper's cache).
3. nodes are compacted (real ones first, stable) and trimmed to the batch's largest real count; DPFT,
   refinement and the SAP head run *packed* (``layers.Packing``: projections, LN, FFN and SAP on real text
   tokens and real nodes only, SDPA on the padded layout); logits are scattered back to the contract's N with
   ``-inf`` outside ``action_mask``.

The module is the network only: it runs in the dtype of its weights. Mixed precision (bf16 autocast, bf16
weight copies) and the per-episode text cache live in ``models.precision.PrecisionPlanner``, which the stages
wrap around it.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import nn

from etp_rl.envs.contract import (
    ACTION_MASK,
    ATTENTION_MASK,
    DEPTH_FEATS,
    GHOST_OBS,
    INPUT_IDS,
    NODE_MASK,
    NODE_UID,
    PAIR_DIST,
    POS_FTS,
    RGB_FEATS,
    STEP_IDS,
    TASK_ID,
    VIEW_CAND,
    view_angle_features,
)
from etp_rl.models.config import PlannerConfig
from etp_rl.models.graph import DPFTEncoder
from etp_rl.models.heads import MLMHead, SAPHead, TextGuidedRefinement
from etp_rl.models.layers import Packing, additive_key_mask
from etp_rl.models.panorama import PanoramaEncoder
from etp_rl.models.text_encoder import TextEncoder, load_pretrained_text_encoder

__all__ = ["PARTS", "TEXT_EMBEDS", "ETPPlanner", "make_planner"]

EncodeKeys = Callable[[torch.Tensor], torch.Tensor]
"""Instruction keys [U,1+L'] (task id, then token ids with -1 padding) -> embeddings [U,L',H]."""

EncodePanos = Callable[[torch.Tensor, Callable[[torch.Tensor], torch.Tensor]], torch.Tensor]
"""``(ids [U] sorted panorama ids, encode(which [K] indices into ids) -> [K,12,H]) -> [U,12,H]``: how the distinct
panoramas of a call are encoded (e.g. the precision wrapper's cache reuses the previous call's)."""

log = logging.getLogger(__name__)

TEXT_EMBEDS = ("instruction", "text_embeds")
"""Optional observation key: precomputed text embeddings [B,L',H] (L' <= L), used instead of the encoder."""

PARTS = {
    "text": "text_encoder",
    "pano": "pano_encoder",
    "dpft": "dpft",  # graph embedding (pos/step/task), sprel map and the DPFT layers: the reference global_encoder
    "refine": "refine",
    "sap_head": "sap_head",
    "mlm_head": "mlm_head",
}
"""Names accepted by ``freeze`` -> submodule attribute."""


def _encode_all(ids: torch.Tensor, encode: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    return encode(torch.arange(ids.numel(), device=ids.device))


def _trim_len(mask: torch.Tensor) -> int:
    """Length of the shortest prefix holding every real token of the batch (>= 1)."""
    ar = torch.arange(1, mask.shape[-1] + 1, device=mask.device)
    return max(int((ar * mask).max()), 1)


class ETPPlanner(nn.Module):
    """ETP-R1 planner. ``forward(obs) -> logits [*batch, N]`` (``-inf`` where ``action_mask`` is False).

    Args:
        cfg: a ``PlannerConfig`` (or a mapping of its fields).

    Examples:
        >>> from etp_rl.envs.contract import synthetic_observation
        >>> planner = ETPPlanner(PlannerConfig()).eval()
        >>> planner(synthetic_observation(2)).shape
        torch.Size([2, 65])
    """

    def __init__(self, cfg: PlannerConfig | dict):
        super().__init__()
        cfg = PlannerConfig.from_dict(cfg)
        self.cfg = cfg
        self.text_encoder = TextEncoder(cfg)
        self.pano_encoder = PanoramaEncoder(cfg)
        self.dpft = DPFTEncoder(cfg)
        self.refine = TextGuidedRefinement(cfg)
        self.sap_head = SAPHead(cfg)
        self.mlm_head = MLMHead(cfg, self.text_encoder.embeddings.word_embeddings)
        self.register_buffer("view_angles", view_angle_features(), persistent=False)
        self.dropout_in_frozen = cfg.dropout_in_frozen
        self.frozen_parts: tuple[str, ...] = ()
        self.apply(self._init_weights)
        if cfg.pretrained_text:
            load_pretrained_text_encoder(self.text_encoder, cfg.pretrained_text)

    @staticmethod
    def _init_weights(m: nn.Module) -> None:
        # BERT init (std 0.02); padding rows of the task tables stay zero
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)
            if m.padding_idx is not None:
                m.weight.data[m.padding_idx].zero_()

    # ------------------------------------------------------------------ modes
    def train(self, mode: bool = True) -> ETPPlanner:
        """Like ``nn.Module.train``; frozen parts stay in eval unless ``dropout_in_frozen`` (docs/reference.md §8.3)."""
        super().train(mode)
        if mode and not self.dropout_in_frozen:
            for part in self.frozen_parts:
                getattr(self, PARTS[part]).eval()
        return self

    def _part_frozen(self, part: str) -> bool:
        return not any(p.requires_grad for p in getattr(self, PARTS[part]).parameters())

    def _maybe_no_grad(self, part: str):
        return torch.no_grad() if self._part_frozen(part) else contextlib.nullcontext()

    # ------------------------------------------------------------------ text
    def encode_text(self, input_ids: torch.Tensor, attention_mask: torch.Tensor, task_id: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode [B,L] instructions, trimmed to the batch's longest real length. Returns ([B,L',H], [B,L'] bool)."""
        mask = attention_mask.bool()
        Lt = _trim_len(mask)
        ids, mask = input_ids[:, :Lt], mask[:, :Lt]
        with self._maybe_no_grad("text"):
            return self.text_encoder(ids, mask, task_id), mask

    def text_features(self, input_ids: torch.Tensor, attention_mask: torch.Tensor, task_id: torch.Tensor,
                      encode_keys: EncodeKeys | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``encode_text`` once per distinct instruction in the batch -> ([B,L',H], [B,L'] bool).

        ``encode_keys`` maps the distinct instruction keys to their embeddings (default ``self.encode_keys``)."""
        mask = attention_mask.bool()
        Lt = _trim_len(mask)
        key = torch.cat([task_id[:, None], input_ids[:, :Lt].masked_fill(~mask[:, :Lt], -1)], 1)  # [B,1+Lt]
        uniq, inv = torch.unique(key, dim=0, return_inverse=True)
        emb = (encode_keys or self.encode_keys)(uniq)
        return emb[inv][:, :Lt], mask[:, :Lt]

    def encode_keys(self, keys: torch.Tensor) -> torch.Tensor:
        """Instruction keys [U,1+L'] (task id, token ids, -1 = padding) -> embeddings [U,L'',H] (L'' <= L')."""
        m = keys[:, 1:] >= 0
        emb, _ = self.encode_text(keys[:, 1:].clamp_min(0), m, keys[:, 0])
        return emb

    # ------------------------------------------------------------------ graph
    def node_features(self, rgb: torch.Tensor, depth: torch.Tensor, cand: torch.Tensor, ghost_obs: torch.Tensor,
                      node_mask: torch.Tensor, node_uid: torch.Tensor | None = None,
                      encode_panos: EncodePanos | None = None) -> torch.Tensor:
        """[B,N,H] node image features: STOP zeros, visited = mean of its 12 view tokens, ghost = mean of its obs.

        ``node_uid`` [B,Nv] (optional): panorama ids; in eval mode each distinct id is encoded once."""
        B, Nv, V = rgb.shape[:3]
        Ng = ghost_obs.shape[1]
        if node_mask.shape[1] != 1 + Nv + Ng:
            raise ValueError(
                f"node_mask has N={node_mask.shape[1]} but rgb_feats/ghost_obs give 1 + {Nv} + {Ng} nodes"
            )
        vis_real = node_mask[:, 1 : 1 + Nv]
        type_row = self.text_encoder.view_type_row()
        with self._maybe_no_grad("pano"):
            wdt = self.pano_encoder.rgb_linear.weight.dtype  # bf16 on the bf16-inference path, else fp32
            rows = vis_real.reshape(-1).nonzero().squeeze(1)  # [R] flat (b, slot) of the real visited panoramas
            angles = self.view_angles.to(wdt)

            def encode(sel: torch.Tensor) -> torch.Tensor:  # [K] flat rows -> [K,12,H]
                b, j = sel // Nv, sel % Nv
                return self.pano_encoder(rgb[b, j].to(wdt), depth[b, j].to(wdt), angles, cand[b, j], type_row)

            if node_uid is None or self.pano_encoder.training:
                out = encode(rows)  # [R,12,H]
            else:  # one encoding per distinct panorama
                if node_uid.shape != vis_real.shape:
                    raise ValueError(f"node_uid has shape {tuple(node_uid.shape)}, expected [B,Nv] = "
                                     f"{tuple(vis_real.shape)} (one id per visited slot)")
                uid = node_uid.reshape(-1)[rows]
                ids, inv = torch.unique(uid, return_inverse=True)  # [U] sorted, [R]
                first = torch.full_like(ids, rows.numel()).scatter_reduce(0, inv, torch.arange(rows.numel(),
                                                                          device=inv.device), "amin")
                src = rows[first]  # [U] a row holding each id
                out = (encode_panos or _encode_all)(ids, lambda which: encode(src[which]))[inv]
        tok = out.new_zeros(B, Nv, V, out.shape[-1]).index_put((vis_real,), out)
        visited = tok.mean(2)  # [B,Nv,H]
        valid = ghost_obs[..., 0] >= 0  # [B,Ng,M]
        flat = (ghost_obs[..., 0] * V + ghost_obs[..., 1]).clamp_min(0).reshape(B, -1)
        seen = tok.reshape(B, Nv * V, -1).gather(1, flat[..., None].expand(-1, -1, tok.shape[-1]))
        seen = seen.view(B, Ng, -1, tok.shape[-1]) * valid[..., None]
        ghosts = seen.sum(2) / valid.sum(2).clamp_min(1)[..., None].to(seen.dtype)
        return torch.cat([tok.new_zeros(B, 1, tok.shape[-1]), visited, ghosts], 1)

    def graph_forward(self, text: torch.Tensor, text_mask: torch.Tensor, obs: TensorDictBase,
                      encode_panos: EncodePanos | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """DPFT + refinement + SAP on a flat [B] batch. Returns (text [B,L',H], graph [B,Nc,H], logits [B,N]);
        padding rows of text/graph are zeros (they are never computed)."""
        node_mask = obs[NODE_MASK].bool()
        img = self.node_features(obs[RGB_FEATS], obs[DEPTH_FEATS], obs[VIEW_CAND].bool(), obs[GHOST_OBS], node_mask,
                                 obs.get(NODE_UID, None), encode_panos)
        B, N = node_mask.shape
        # compact: real nodes first (stable), trimmed to the batch's largest real count
        Nc = int(node_mask.sum(1).max())
        idx = torch.argsort((~node_mask).to(torch.int8), dim=1, stable=True)[:, :Nc]  # [B,Nc]
        take = lambda x: x.gather(1, idx.view(B, Nc, *([1] * (x.dim() - 2))).expand(B, Nc, *x.shape[2:]))
        mask_c = take(node_mask)
        pair = obs[PAIR_DIST].gather(1, idx[:, :, None].expand(B, Nc, N)).gather(2, idx[:, None, :].expand(B, Nc, Nc))
        graph = self.dpft.embed(take(img), take(obs[STEP_IDS]), obs[TASK_ID], mask_c, take(obs[POS_FTS]).to(img.dtype))
        text_add = additive_key_mask(text_mask, graph.dtype)
        # packed streams: every projection / LN / FFN of DPFT, refinement and SAP runs on real rows only
        t_pk, g_pk = Packing(text_mask), Packing(mask_c)
        tp, gp = self.dpft.forward_packed(t_pk.pack(text), t_pk, text_add, g_pk.pack(graph), g_pk, pair)
        refined = self.refine.forward_packed(gp, g_pk, tp, t_pk, text_add)
        logits_p = self.sap_head(torch.cat([gp, refined], -1)).float()  # [G] real nodes
        dest = (idx + torch.arange(B, device=idx.device)[:, None] * N).reshape(-1)[g_pk.idx]  # flat [B*N] slots
        logits = logits_p.new_full((B * N,), float("-inf")).index_copy(0, dest, logits_p).view(B, N)
        logits = logits.masked_fill(~obs[ACTION_MASK].bool(), float("-inf"))
        return t_pk.unpack(tp), g_pk.unpack(gp), logits

    # ------------------------------------------------------------------ public passes
    def forward(self, obs: TensorDictBase, encode_keys: EncodeKeys | None = None,
                encode_panos: EncodePanos | None = None) -> torch.Tensor:
        """Observation TensorDict (any batch shape) -> SAP logits [*batch, N], -inf on illegal actions.

        ``encode_keys``: see ``text_features`` (unused when ``obs`` holds ``TEXT_EMBEDS``); ``encode_panos``: see
        ``EncodePanos`` (used with ``node_uid`` in eval mode)."""
        shape = obs.batch_size
        flat = obs.reshape(-1) if len(shape) != 1 else obs
        if TEXT_EMBEDS in flat.keys(include_nested=True):
            text = flat[TEXT_EMBEDS]
            wdt = self.pano_encoder.rgb_linear.weight.dtype
            if wdt == torch.bfloat16:  # on bf16 weights the whole pass runs in bf16
                text = text.to(wdt)
            text_mask = flat[ATTENTION_MASK].bool()[:, : text.shape[1]]
        else:
            text, text_mask = self.text_features(flat[INPUT_IDS], flat[ATTENTION_MASK], flat[TASK_ID], encode_keys)
        _, _, logits = self.graph_forward(text, text_mask, flat, encode_panos)
        return logits.reshape(*shape, -1)

    def mlm_logits(self, input_ids_masked: torch.Tensor, attention_mask: torch.Tensor, task_id: torch.Tensor,
                   obs: TensorDictBase | None = None, positions: torch.Tensor | None = None) -> torch.Tensor:
        """MLM logits for pretraining, from the DPFT text stream when a graph ``obs`` [B] is given (reference,
        docs/reference.md §6), else from the text encoder.

        ``positions`` [B,L] bool selects the predicted tokens -> [P, vocab]; without it -> [B, L', vocab] over
        the batch's trimmed length L'.
        """
        text, mask = self.encode_text(input_ids_masked, attention_mask, task_id)
        if obs is not None:
            text, _, _ = self.graph_forward(text, mask, obs)
        if positions is not None:
            pos = positions.bool()
            if pos[:, text.shape[1]:].any():
                raise ValueError("mlm_logits: positions select padding tokens beyond the real text")
            text = text[pos[:, : text.shape[1]]]
        return self.mlm_head(text).float()


def make_planner(cfg: PlannerConfig | dict) -> ETPPlanner:
    """Build the planner from ``cfg.model`` (a ``PlannerConfig`` or an OmegaConf/dict node)."""
    if hasattr(cfg, "items") and not isinstance(cfg, PlannerConfig):
        cfg = {k: v for k, v in cfg.items()}
    return ETPPlanner(cfg)
