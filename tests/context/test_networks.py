from __future__ import annotations

import torch
from torch import nn

from vagn.context.networks import CircularConv1d, ScanBranch
from vagn.runtime.model_file import torchscript_notices_silenced


def test_circular_conv_equals_torch_s_circular_padding() -> None:
    torch.manual_seed(0)
    for kernel in (1, 3, 5):
        ours = CircularConv1d(2, 4, kernel)
        reference = nn.Conv1d(2, 4, kernel, padding=kernel // 2, padding_mode="circular",
                              bias=False)
        reference.weight.data.copy_(ours.conv.weight.data)
        x = torch.rand(3, 2, 180)
        assert torch.allclose(ours(x), reference(x), atol=1e-6)


def test_the_scan_embedding_says_ahead_or_behind_but_not_the_bearing() -> None:
    """A bin reads the same at any bearing ahead of the robot (rotating the scan by a multiple
    of the pooling stride, 2 × 2 beams, within the front half leaves the embedding as it is),
    and differently once it is behind. Beam 0 of the 180 is −π, directly behind: the half
    ahead is beams 44–135."""
    torch.manual_seed(0)
    branch = ScanBranch().eval()

    def bin_at(beam: int) -> torch.Tensor:
        scan = torch.ones(1, 180)
        scan[0, beam:beam + 4] = 0.1  # a bin-sized object
        return scan

    ahead, ahead_rotated, behind = bin_at(64), bin_at(104), bin_at(164)
    with torch.no_grad():
        assert torch.allclose(branch(ahead), branch(ahead_rotated), atol=1e-6)
        assert not torch.allclose(branch(ahead), branch(behind), atol=1e-3)
        assert not torch.allclose(branch(ahead), branch(torch.ones(1, 180)), atol=1e-3)
    with torchscript_notices_silenced():
        scripted = torch.jit.script(branch)
    with torch.no_grad():
        for scan in (ahead, behind, torch.rand(3, 90)):
            assert torch.allclose(scripted(scan), branch(scan), atol=1e-6)
