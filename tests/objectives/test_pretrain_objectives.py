"""MLM masking follows the 15 % / 80-10-10 rule; SAP and MLM losses equal plain cross-entropy on known inputs."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from etp_rl.objectives.pretrain import mask_tokens, mlm_loss, sap_loss


def test_mask_tokens_rates_and_specials():
    g = torch.Generator().manual_seed(0)
    ids = torch.randint(2000, 30000, (256, 60), generator=g)
    ids[:, 0] = 101
    am = torch.arange(60)[None] < torch.randint(5, 60, (256, 1), generator=g)
    ids[~am] = 0
    masked, labels = mask_tokens(ids, am, mask_token_id=103, vocab_size=30522, generator=g)
    sel = labels != -100
    rate = sel.sum() / (am.sum() - 256)
    assert 0.13 < rate < 0.18
    assert not sel[:, 0].any() and not sel[~am].any()  # never [CLS] or padding
    assert torch.equal(labels[sel], ids[sel])
    assert 0.77 < (masked[sel] == 103).float().mean() < 0.83
    assert torch.equal(masked[~sel], ids[~sel])
    assert sel.any(-1).all()  # every row with maskable tokens gets at least one mask


def test_losses_match_cross_entropy():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(5, 7, generator=g)
    mask = torch.ones(5, 7, dtype=torch.bool)
    mask[:, 3] = False
    target = torch.tensor([0, 1, 2, -100, 6])
    loss, acc = sap_loss(logits, mask, target)
    ref = F.cross_entropy(logits.masked_fill(~mask, float("-inf"))[[0, 1, 2, 4]], target[[0, 1, 2, 4]])
    assert loss.item() == pytest.approx(ref.item(), rel=1e-6)
    mlm_logits = torch.randn(2, 4, 11, generator=g)
    labels = torch.tensor([[-100, 3, -100, 5], [-100, -100, -100, 10]])
    loss, acc = mlm_loss(mlm_logits, labels)
    sel = labels != -100
    assert loss.item() == pytest.approx(F.cross_entropy(mlm_logits[sel], labels[sel]).item(), rel=1e-6)


if __name__ == "__main__":
    pytest.main([__file__])
