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
SCAN_CHANNELS = (16, 32, 32)
SCAN_KERNEL = 5  #: beams (±4° at the default 180 beams)
HEAD_HIDDEN = 64
DROPOUT = 0.3


class ImageBranch(nn.Module):
    """Normalise, then four × (3×3 conv, batch norm, ReLU, 2×2 max-pool), then a linear
    embedding of the feature map's global mean and maximum per channel.

    Global pooling makes the embedding say *what* is in view (the ground's colour, a bin's
    colour and size) rather than *where on the course* the robot is: a flattened map lets the
    network memorise the course's layout from the walls, which does not transfer to another
    run (measured before the default course's slivers were mended: 56% agreement on a demo
    with another seed, against 91% pooled), let alone another course. It also keeps the head
    independent of the input size.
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
        normalised = (image - self.mean) / self.std  # type: ignore[operator]
        # channels-last is oneDNN's fast layout for these convolutions and max-pools on a CPU:
        # training a third faster, one frame's inference 5.5 → 3.6 ms (eager, one thread)
        maps = self.features(normalised.contiguous(memory_format=torch.channels_last))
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


class ScanBranch(nn.Module):
    """The pooled scan (beams all round the robot, ranges scaled to [0, 1]) → an embedding:
    three 1-D convolutions with circular padding (the scan wraps round at ±π), then the
    feature map's mean and maximum per channel over the middle half of the beams (ahead of
    the robot, for a scan that starts behind it as a 360° scan from −π does) and over the
    other half (behind it), then a linear layer.

    Like the image branch's pooling, this says *what* is around the robot (a bin-sized object
    within a metre, a wall) rather than at which bearing: a bin of a context that the camera
    has already passed is beside or behind the robot, at a different beam each time. Measured
    on the seed-7 demo (before the default course's slivers were mended) against a fully
    connected embedding of the same beams: CH recall 95% instead of 53%, agreement 93.2%
    instead of 89.0%. Pooling the two halves apart keeps the one bearing that tells
    contexts apart near their ends, whether a bin is still ahead or already behind: on the
    mended course, training seeds 0 / 1 / 2 (one initialisation each, the held-out model
    exported), the lowest recall on the seed-7 demo rose from
    82.6 / 81.0 / 80.5% (one pool over all beams) to 89.2 / 82.8 / 86.2%, agreement from
    95.1 / 94.2 / 93.2% to 95.1 / 95.3 / 95.7%. The mirror augmentation maps each half onto
    itself.
    """

    def __init__(self, embedding: int = SCAN_EMBEDDING) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 1
        for i, c_out in enumerate(SCAN_CHANNELS):
            if i:
                layers.append(nn.MaxPool1d(2))
            layers += [CircularConv1d(c_in, c_out, SCAN_KERNEL), nn.BatchNorm1d(c_out),
                       nn.ReLU(inplace=True)]
            c_in = c_out
        self.features = nn.Sequential(*layers)
        self.embed = nn.Sequential(nn.Linear(4 * c_in, embedding), nn.ReLU(inplace=True))

    def forward(self, scan: torch.Tensor) -> torch.Tensor:
        maps = self.features(scan.unsqueeze(1))
        n = maps.shape[2]
        quarter = n // 4
        ahead = maps[:, :, quarter:n - quarter]
        behind = torch.cat([maps[:, :, n - quarter:], maps[:, :, :quarter]], dim=2)
        return self.embed(torch.cat([ahead.mean(dim=2), ahead.amax(dim=2),
                                     behind.mean(dim=2), behind.amax(dim=2)], dim=1))


class CircularConv1d(nn.Module):
    """A 1-D convolution over a signal that wraps round. The padding is spelled out as a
    concatenation (rather than `padding_mode="circular"`) so that TorchScript and the ONNX
    exporter both see plain slices."""

    def __init__(self, c_in: int, c_out: int, kernel: int) -> None:
        super().__init__()
        self.pad = kernel // 2
        self.conv = nn.Conv1d(c_in, c_out, kernel, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.pad == 0:  # x[:, :, -0:] would be all of x
            return self.conv(x)
        return self.conv(torch.cat([x[:, :, -self.pad:], x, x[:, :, :self.pad]], dim=2))


class ContextNetVG(nn.Module):
    """VG: the image branch concatenated with the scan branch's embedding → K logits."""

    def __init__(self, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float]) -> None:
        super().__init__()
        self.image = ImageBranch(input_hw, mean_rgb, std_rgb)
        self.scan = ScanBranch()  # any number of beams: the scan branch pools globally
        self.head = mlp((IMAGE_EMBEDDING + SCAN_EMBEDDING, HEAD_HIDDEN, num_contexts), DROPOUT)

    def forward(self, image: torch.Tensor, scan: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.image(image), self.scan(scan)], dim=1))


class MemoryNetV(nn.Module):
    """V with memory: the image branch (one set of weights) embeds the current frame and the
    frame from `memory_m` of travel back, and the two embeddings are concatenated before the
    head (`MemoryNetVG`: and the scan's).

    The file's graph takes the past frame's *embedding*, so the robot embeds each frame once
    and keeps the embeddings (`vagn.runtime.memory.FrameMemory`):
    `forward(image, past_embedding, has_past) -> (logits, embedding)`, where `has_past` (N×1,
    0 or 1) says whether a past frame is given; where it is 0 the current frame's embedding
    stands in (the start, a stop, lost odometry), in the same call. Training feeds both frames'
    pixels (`fit_forward`)."""

    def __init__(self, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float], scan_embedding: int = 0) -> None:
        super().__init__()
        self.image = ImageBranch(input_hw, mean_rgb, std_rgb)
        self.head = mlp((2 * IMAGE_EMBEDDING + scan_embedding, HEAD_HIDDEN, num_contexts),
                        DROPOUT)

    def classify(self, now: torch.Tensor, past: torch.Tensor, has_past: torch.Tensor,
                 scan_part: torch.Tensor | None) -> torch.Tensor:
        past = has_past * past + (1.0 - has_past) * now
        if scan_part is None:
            return self.head(torch.cat([now, past], dim=1))
        return self.head(torch.cat([now, past, scan_part], dim=1))

    def forward(self, image: torch.Tensor, past_embedding: torch.Tensor,
                has_past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        now = self.image(image)
        return self.classify(now, past_embedding, has_past, None), now

    def embed_pair(self, image: torch.Tensor,
                   past_image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # The past frame's embedding is computed without a gradient: the image branch learns
        # from the current frames (whose embeddings are the past ones' later, with the same
        # weights), and a training step costs 4 instead of 6 passes of the branch.
        with torch.no_grad():
            past = self.image(past_image)
        return self.image(image), past

    def fit_forward(self, image: torch.Tensor, past_image: torch.Tensor, has_past: torch.Tensor,
                    scan: torch.Tensor) -> torch.Tensor:
        """Logits from both frames' pixels (training, validation); `scan` is unused."""
        now, past = self.embed_pair(image, past_image)
        return self.classify(now, past, has_past, None)


class MemoryNetVG(MemoryNetV):
    """VG with memory (see `MemoryNetV`): `forward(image, scan, past_embedding, has_past) ->
    (logits, embedding)`."""

    def __init__(self, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
                 std_rgb: Sequence[float]) -> None:
        super().__init__(num_contexts, input_hw, mean_rgb, std_rgb, SCAN_EMBEDDING)
        self.scan = ScanBranch()

    def forward(self, image: torch.Tensor, scan: torch.Tensor,  # type: ignore[override]
                past_embedding: torch.Tensor,
                has_past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        now = self.image(image)
        return self.classify(now, past_embedding, has_past, self.scan(scan)), now

    def fit_forward(self, image: torch.Tensor, past_image: torch.Tensor, has_past: torch.Tensor,
                    scan: torch.Tensor) -> torch.Tensor:
        now, past = self.embed_pair(image, past_image)
        return self.classify(now, past, has_past, self.scan(scan))


def build(modality: str, num_contexts: int, input_hw: Sequence[int], mean_rgb: Sequence[float],
          std_rgb: Sequence[float], memory: bool = False) -> nn.Module:
    if memory:
        net = MemoryNetV if modality == "v" else MemoryNetVG
        return net(num_contexts, input_hw, mean_rgb, std_rgb)
    if modality == "v":
        return ContextNetV(num_contexts, input_hw, mean_rgb, std_rgb)
    return ContextNetVG(num_contexts, input_hw, mean_rgb, std_rgb)
