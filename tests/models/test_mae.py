"""MAE forward: reconstruction, MSE against the full tactile image, the mask token's role."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from touchwild.models.config import preset
from touchwild.models.mae import MAE
from touchwild.models.masking import random_masking


def test_forward_returns_reconstruction_loss_and_features():
    torch.manual_seed(0)
    mae = MAE(preset("smoke")).eval()
    image, tactile = torch.rand(4, 3, 32, 32), torch.rand(4, 768)
    mask = random_masking(4, torch.Generator().manual_seed(0))
    out = mae(image, tactile, mask)
    assert out.reconstruction.shape == (4, 1, 24, 32) and out.features.shape == (4, 128)
    assert out.reconstruction.min() > 0 and out.reconstruction.max() < 1
    torch.testing.assert_close(out.loss, F.mse_loss(out.reconstruction, tactile.reshape(4, 1, 24, 32)))


def test_the_mask_token_is_what_the_encoder_sees_in_masked_patches():
    torch.manual_seed(0)
    mae = MAE(preset("smoke")).eval()
    image, tactile = torch.rand(2, 3, 32, 32), torch.rand(2, 1, 24, 32)
    mask = random_masking(2, torch.Generator().manual_seed(0), unmasked_share=0.0)
    mae(image, tactile, mask).loss.backward()
    assert mae.mask_token.grad is not None and mae.mask_token.grad.abs().sum() > 0
    full = mae(image, tactile, None).reconstruction
    assert not torch.allclose(full, mae(image, tactile, mask).reconstruction)
    # Masked patches carry no trace of the tactile values beneath them.
    assert bool(mask[:, 0].all())
    other = tactile.clone()
    other[:, :, :4, :4] = 1 - tactile[:, :, :4, :4]  # patch 0
    torch.testing.assert_close(mae(image, tactile, mask).features, mae(image, other, mask).features)
