"""The paper's networks: an image branch of four convolution + max-pooling layers, and a scan
embedding for VG. Normalisation of the RGB input is the network's first operation (buffers
saved with it), so the exported file carries it and the robot feeds plain RGB in [0, 1].

The end-to-end baselines of the evaluation reuse `ImageBranch` and `mlp`, so "the same four
conv + max-pool layers" is the same code.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

IMAGE_CHANNELS = (16, 32, 32, 64)
IMAGE_EMBEDDING = 128
SCAN_EMBEDDING = 64
HEAD_HIDDEN = 64
DROPOUT = 0.3


class ImageBranch(nn.Module):
    """Normalise, then four × (3×3 conv, batch norm, ReLU, 2×2 max-pool), then a linear
    embedding of the feature map's global mean and maximum per channel.

    Global pooling makes the embedding say *what* is in view (the ground's colour, a bin's
    colour and size) rather than *where on the course* the robot is: a flattened map lets the
    network memorise the course's layout from the walls, which does not transfer to another
    run (measured: 56% agreement on a demo with another seed, against 91% pooled), let alone
    another course. It also keeps the head independent of the input size.
    """

    def __init__(self, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float], embedding: int = IMAGE_EMBEDDING) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean_rgb, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(std_rgb, dtype=torch.float32).view(1, 3, 1, 1))
        layers: list[nn.Module] = []
        c_in = 3
        for c_out in IMAGE_CHANNELS:
            layers += [nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out),
                       nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            c_in = c_out
        self.features = nn.Sequential(*layers)
        self.embed = nn.Sequential(nn.Linear(2 * c_in, embedding), nn.ReLU(inplace=True))

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        maps = self.features((image - self.mean) / self.std)  # type: ignore[operator]
        pooled = torch.cat([maps.mean(dim=(2, 3)), maps.amax(dim=(2, 3))], dim=1)
        return self.embed(pooled)


def mlp(sizes: Sequence[int], dropout: float = 0.0) -> nn.Sequential:
    """Linear layers with ReLU between them (and dropout before the last), none after it."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        if i == len(sizes) - 2 and dropout > 0:
            layers.append(nn.Dropout(dropout))
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class ContextNetV(nn.Module):
    """V: the image alone → K context logits."""

    def __init__(self, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float]) -> None:
        super().__init__()
        self.image = ImageBranch(input_hw, mean_rgb, std_rgb)
        self.head = mlp((IMAGE_EMBEDDING, HEAD_HIDDEN, num_contexts), DROPOUT)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.head(self.image(image))


class ContextNetVG(nn.Module):
    """VG: the image branch concatenated with an embedding of the pooled scan → K logits."""

    def __init__(self, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float], scan_beams: int) -> None:
        super().__init__()
        self.image = ImageBranch(input_hw, mean_rgb, std_rgb)
        self.scan = nn.Sequential(mlp((scan_beams, SCAN_EMBEDDING, SCAN_EMBEDDING)),
                                  nn.ReLU(inplace=True))
        self.head = mlp((IMAGE_EMBEDDING + SCAN_EMBEDDING, HEAD_HIDDEN, num_contexts), DROPOUT)

    def forward(self, image: torch.Tensor, scan: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.image(image), self.scan(scan)], dim=1))


def build(modality: str, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
          std_rgb: Sequence[float], scan_beams: int) -> nn.Module:
    if modality == "v":
        return ContextNetV(num_contexts, input_hw, mean_rgb, std_rgb)
    return ContextNetVG(num_contexts, input_hw, mean_rgb, std_rgb, scan_beams)
