"""Image augmentation of the camera tracks' training batches."""

from __future__ import annotations

import torch
from torch.nn import functional as F


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """DrQ's random shift: each image (N, C, H, W) padded by ``pad`` pixels (edge values)
    and cropped back to (H, W) at an offset drawn on ``generator`` (CPU), one per image;
    ``pad`` 0 returns the input.

    Example:
        >>> img = torch.arange(16.0).view(1, 1, 4, 4)
        >>> random_shift(img, 0, torch.Generator()).equal(img)
        True
    """
    if pad == 0:
        return images
    n, _, h, w = images.shape
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    dy = torch.randint(0, 2 * pad + 1, (n,), generator=generator).to(images.device)
    dx = torch.randint(0, 2 * pad + 1, (n,), generator=generator).to(images.device)
    rows = (torch.arange(h, device=images.device)[None] + dy[:, None])[:, :, None]   # (N, H, 1)
    cols = (torch.arange(w, device=images.device)[None] + dx[:, None])[:, None, :]   # (N, 1, W)
    batch = torch.arange(n, device=images.device)[:, None, None]
    return padded.permute(0, 2, 3, 1)[batch, rows, cols].permute(0, 3, 1, 2)       # (N, C, H, W)
