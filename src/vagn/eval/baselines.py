"""The paper's end-to-end baselines, behaviour-cloned on the demonstration (Section IV-A):

* **E2E-G**: the laser scan and the 2-D local goal → MLP [128, 128, 64, 2] → (v, ω);
* **E2E-V**: the image through the context predictor's four conv + max-pool layers, its
  embedding concatenated with the local goal → MLP [128, 128, 64, 2] → (v, ω);
* **E2E-VG**: the image embedding, the scan and the local goal → MLP [128, 128, 64, 2].

They get the context predictor's care: the same preprocessing (`vagn.runtime.preprocess`), the
same time-respecting validation split, augmentation (a mirror image also mirrors the scan, the
local goal and the turn rate), input and target normalisation, early stopping on the
validation loss. Targets are (v, ω) divided by the robot's limits; the loss is the squared
error weighted as the tuning objective's H (weight_v, weight_w).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from vagn.config import Config
from vagn.context.data import load_frames, split_by_time
from vagn.context.networks import IMAGE_EMBEDDING, ImageBranch, mlp
from vagn.context.train import augment
from vagn.ingest import Demo
from vagn.runtime.preprocess import image_to_input, scan_to_input

E2E_METHODS = ("E2E-G", "E2E-V", "E2E-VG")
MLP_SIZES = (128, 128, 64, 2)  # the paper's head


class EndToEnd(nn.Module):
    """(image, scan, local goal) → (v, ω) in units of the robot's limits; each method uses
    only its own inputs."""

    def __init__(self, method: str, input_hw: tuple[int, int], mean_rgb: tuple[float, ...],
                 std_rgb: tuple[float, ...], scan_beams: int) -> None:
        super().__init__()
        if method not in E2E_METHODS:
            raise ValueError(method)
        self.method = method
        self.uses_image = method in ("E2E-V", "E2E-VG")
        self.uses_scan = method in ("E2E-G", "E2E-VG")
        width = 2 + (IMAGE_EMBEDDING if self.uses_image else 0)
        width += scan_beams if self.uses_scan else 0
        self.image = ImageBranch(input_hw, mean_rgb, std_rgb) if self.uses_image else None
        self.head = mlp((width, *MLP_SIZES))

    def forward(self, image: torch.Tensor, scan: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        parts = [goal]
        if self.image is not None:
            parts.append(self.image(image))
        if self.uses_scan:
            parts.append(scan)
        return self.head(torch.cat(parts, dim=1))


@dataclass
class EndToEndPolicy:
    """A trained baseline and what it needs to act on raw sensor data."""

    method: str
    network: EndToEnd
    input_hw: tuple[int, int]
    scan_beams: int
    scan_clip_m: float
    goal_scale_m: float
    v_scale_mps: float
    w_scale_radps: float
    val_loss: float
    epochs_run: int

    def command(self, image_rgb: np.ndarray | None, scan_m: np.ndarray,
                local_goal_xy: np.ndarray) -> tuple[float, float]:
        """(v_mps, w_radps) for one frame; `image_rgb` is the latest camera frame."""
        if self.network.uses_image and image_rgb is not None:
            img = torch.from_numpy(image_to_input(image_rgb, "rgb8", self.input_hw))[None]
        else:
            img = torch.zeros(1, 3, *self.input_hw)
        scan = torch.from_numpy(scan_to_input(scan_m, self.scan_beams, self.scan_clip_m))[None]
        goal = torch.from_numpy((np.asarray(local_goal_xy, dtype=np.float32)
                                 / np.float32(self.goal_scale_m))[None])
        with torch.no_grad():
            out = self.network(img, scan, goal)[0].numpy()
        return float(out[0] * self.v_scale_mps), float(out[1] * self.w_scale_radps)


def train_end_to_end(method: str, demo_dir: Path, config: Config, seed: int = 0,
                     epochs: int | None = None) -> EndToEndPolicy:
    """Behaviour-clone `method` on the demo (its segments give the validation split)."""
    cfg = config.context
    frames = load_frames(Path(demo_dir), cfg.input_size, cfg.scan_beams, cfg.scan_clip_m)
    demo = Demo.load(demo_dir)
    goal_scale = config.ingest.local_goal_lookahead_m
    v_scale, w_scale = config.robot.max_vel_x_mps, config.robot.max_vel_theta_radps
    goals = torch.from_numpy((np.asarray(demo.local_goal) / goal_scale).astype(np.float32))
    cmd = np.asarray(demo.command)
    targets = torch.from_numpy(np.column_stack([cmd[:, 0] / v_scale,
                                                cmd[:, 1] / w_scale]).astype(np.float32))
    rng = np.random.default_rng(seed)
    train_idx, val_idx = split_by_time(frames.labels, cfg.val_fraction, cfg.guard_steps, rng,
                                       frames.contexts)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    images, scans = torch.from_numpy(frames.images), torch.from_numpy(frames.scans)
    mean = images[train_idx].mean(dim=(0, 2, 3))
    std = images[train_idx].std(dim=(0, 2, 3)).clamp_min(1e-3)
    net = EndToEnd(method, cfg.input_size, tuple(float(v) for v in mean),
                   tuple(float(v) for v in std), cfg.scan_beams)
    # the tuning objective's H, expressed in the scaled units
    weight = torch.tensor([config.tune.weight_v * v_scale**2, config.tune.weight_w * w_scale**2],
                          dtype=torch.float32)
    weight = weight / weight.sum()
    optim = torch.optim.AdamW(net.parameters(), lr=cfg.learning_rate,
                              weight_decay=cfg.weight_decay)
    n_epochs = cfg.epochs if epochs is None else epochs
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optim, T_max=n_epochs)

    def loss_of(idx: np.ndarray, train: bool) -> torch.Tensor:
        x, s, g, y = images[idx], scans[idx], goals[idx], targets[idx]
        if train:
            x, s, flip = augment(x, s, cfg.augment, gen)
            sign = torch.where(flip, -1.0, 1.0)
            g = torch.stack([g[:, 0], g[:, 1] * sign], dim=1)
            y = torch.stack([y[:, 0], y[:, 1] * sign], dim=1)
        return (((net(x, s, g) - y) ** 2) * weight).sum(dim=1).mean()

    best, best_state, best_epoch, ran = np.inf, None, 0, 0
    for epoch in range(1, n_epochs + 1):
        ran = epoch
        net.train()
        order = rng.permutation(train_idx)
        for start in range(0, len(order), cfg.batch_size):
            idx = order[start:start + cfg.batch_size]
            if len(idx) < 2:  # batch norm needs two frames
                continue
            loss = loss_of(idx, True)
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
        schedule.step()
        net.eval()
        with torch.no_grad():
            val = float(loss_of(val_idx, False))
        if val < best:
            best, best_epoch, best_state = val, epoch, copy.deepcopy(net.state_dict())
        elif epoch - best_epoch >= cfg.patience:
            break
    assert best_state is not None
    net.load_state_dict(best_state)
    net.eval()
    return EndToEndPolicy(method, net, cfg.input_size, cfg.scan_beams, cfg.scan_clip_m,
                          goal_scale, v_scale, w_scale, best, ran)
