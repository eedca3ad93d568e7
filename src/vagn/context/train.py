"""Training a context network on labelled frames (Eq. 2): class-balanced cross-entropy,
outdoor-image augmentation, early stopping on the validation loss.

Everything random (initialisation, dropout, batch order, augmentation) comes from the seed, and
the augmentation runs on the CPU, so the same seed gives the same weights on the same machine.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from vagn.config import AugmentConfig, ContextConfig
from vagn.context.data import Frames, past_frames
from vagn.context.networks import MemoryNetV, build
from vagn.runtime.memory import MemorySettings

EMA_DECAY = 0.98  # per batch: about 50 batches (2–3 epochs) of memory

#: (epoch, epochs, training loss, validation loss, validation accuracy)
EpochReport = Callable[[int, int, float, float, float], None]


@dataclass
class Trained:
    model: nn.Module  #: the best epoch's weights, in eval mode, on the CPU
    mean_rgb: tuple[float, ...]
    std_rgb: tuple[float, ...]
    best_epoch: int
    epochs_run: int
    history: list[dict[str, float]]
    val_pred: np.ndarray  #: the best model's validation predictions
    val_true: np.ndarray


def memory_settings(cfg: ContextConfig) -> MemorySettings:
    """The memory a network trained with `cfg` has (`memory_m` 0: none)."""
    return MemorySettings(float(cfg.memory_m), (float(cfg.memory_range_m[0]),
                                                float(cfg.memory_range_m[1])),
                          float(cfg.memory_max_age_s))


def pick_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def augment(images: torch.Tensor, scans: torch.Tensor, cfg: AugmentConfig,
            gen: torch.Generator,
            flip: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Brightness, contrast and per-channel gain jitter, a small random shift, and a mirror
    image of half the frames (scan mirrored with it: the world's left-right layout is not
    what tells contexts apart), per frame. Returns the images, the scans and which frames
    were mirrored (a caller with left-right targets mirrors those too). With `flip` given,
    those frames are mirrored (a memory network's past frames: mirrored with their current
    ones)."""
    n = images.shape[0]

    def jitter(shape: tuple[int, ...], amount: float) -> torch.Tensor:
        return 1.0 + (torch.rand(shape, generator=gen) * 2.0 - 1.0) * amount

    mean = images.mean(dim=(1, 2, 3), keepdim=True)
    out = (images - mean) * jitter((n, 1, 1, 1), cfg.contrast) + mean
    out = out * jitter((n, 1, 1, 1), cfg.brightness) * jitter((n, 3, 1, 1), cfg.colour)
    if cfg.crop_px > 0:
        p = cfg.crop_px
        padded = F.pad(out, (p, p, p, p), mode="replicate")
        h, w = images.shape[2], images.shape[3]
        offsets = torch.randint(0, 2 * p + 1, (n, 2), generator=gen)
        out = torch.stack([padded[i, :, dy:dy + h, dx:dx + w]
                           for i, (dy, dx) in enumerate(offsets.tolist())])
    if cfg.shadow > 0:
        # the sun's direction changes from run to run, and with it which walls and bin sides
        # are lit: darken or brighten a random band of columns in every frame
        w = images.shape[3]
        lo = torch.randint(0, w, (n,), generator=gen)
        width = torch.randint(w // 5, w // 2 + 1, (n,), generator=gen)
        cols = torch.arange(w).view(1, w)
        band = (cols >= lo.view(n, 1)) & (cols < (lo + width).view(n, 1))
        gain = jitter((n, 1), cfg.shadow)
        out = out * torch.where(band, gain, torch.ones(1)).view(n, 1, 1, w)
    if flip is None:
        flip = torch.rand(n, generator=gen) < 0.5
    out = torch.where(flip.view(n, 1, 1, 1), out.flip(3), out)
    # a scan runs counter-clockwise from −π: beam j mirrors to beam (B − 1 − j)
    scans = torch.where(flip.view(n, 1), scans.flip(1), scans)
    return out.clamp(0.0, 1.0), scans, flip


def fit(frames: Frames, train_idx: np.ndarray, val_idx: np.ndarray, modality: str,
        cfg: ContextConfig, epochs: int, seed: int,
        on_epoch: EpochReport | None = None, stop_epoch: int | None = None) -> Trained:
    """Train on `train_idx` over a budget of `epochs` and return the epoch with the lowest
    validation loss (early stopping). With `stop_epoch`, validation is skipped and the
    weights after that epoch of the same schedule are returned (the refit on every frame)."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    device = pick_device()
    if device.type == "cuda":
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False
    k = len(frames.contexts)
    train_images = torch.from_numpy(frames.images[train_idx])
    mean = train_images.mean(dim=(0, 2, 3))
    std = train_images.std(dim=(0, 2, 3)).clamp_min(1e-3)
    mean_rgb = tuple(float(v) for v in mean)
    std_rgb = tuple(float(v) for v in std)
    memory = memory_settings(cfg)
    model = build(modality, k, cfg.input_size, mean_rgb, std_rgb, memory.enabled).to(device)
    # An exponential moving average of the weights (and batch-norm statistics) is what is
    # validated and exported: on a few hundred frames single epochs' models jump between
    # minima (validation loss 0.35 … 0.95 from one epoch to the next), their average does not.
    ema = torch.optim.swa_utils.AveragedModel(
        model, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(EMA_DECAY),
        use_buffers=True)
    counts = np.bincount(frames.labels[train_idx], minlength=k).astype(np.float64)
    weights = torch.tensor(counts.sum() / (k * np.maximum(counts, 1)), dtype=torch.float32,
                           device=device)
    optim = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate,
                              weight_decay=cfg.weight_decay)
    # cosine decay to zero over the epoch budget: the last epochs fine-tune instead of jumping
    # between minima, so early stopping picks a settled model
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optim, T_max=epochs)
    labels = torch.from_numpy(frames.labels)
    scans = torch.from_numpy(frames.scans)
    images = torch.from_numpy(frames.images)

    # a memory network's past frames: at validation the runtime's own distance back, in
    # training drawn afresh every epoch from the range the runtime meets, and missing (the
    # current frame in its place, as at the start) for a share of the frames
    mem_rng = np.random.default_rng([seed, 1])  # its own stream: single-frame runs unchanged
    n_frames = len(frames.labels)
    val_past = (past_frames(frames, np.full(n_frames, memory.memory_m), memory)
                if memory.enabled else None)
    train_past = val_past

    def draw_past() -> np.ndarray:
        lo, hi = memory.range_m
        past = past_frames(frames, mem_rng.uniform(lo, hi, n_frames), memory)
        past[mem_rng.random(n_frames) < cfg.memory_missing_p] = -1
        return past

    def forward(net: nn.Module, idx: np.ndarray, train: bool) -> torch.Tensor:
        on = next(net.parameters()).device
        x, s = images[idx], scans[idx]
        flip = None
        if train:
            x, s, flip = augment(x, s, cfg.augment, gen)
        if not memory.enabled:
            args = [x.to(on)] + ([s.to(on)] if modality == "vg" else [])
            return net(*args)
        past_of = train_past if train else val_past
        assert past_of is not None
        j = past_of[idx]
        has = torch.from_numpy((j >= 0).astype(np.float32)).view(-1, 1)
        xp = images[np.where(j >= 0, j, idx)]
        if train:
            xp, _, _ = augment(xp, s, cfg.augment, gen, flip=flip)
        inner = net.module if isinstance(net, torch.optim.swa_utils.AveragedModel) else net
        assert isinstance(inner, MemoryNetV)
        return inner.fit_forward(x.to(on), xp.to(on), has.to(on), s.to(on))

    best_loss, best_state, best_epoch, history = np.inf, None, 0, []
    for epoch in range(1, epochs + 1):
        model.train()
        if memory.enabled:
            train_past = draw_past()
        order = rng.permutation(train_idx)
        total = 0.0
        for start in range(0, len(order), cfg.batch_size):
            idx = order[start:start + cfg.batch_size]
            if len(idx) < 2:  # batch norm needs two frames
                continue
            loss = F.cross_entropy(forward(model, idx, True), labels[idx].to(device), weight=weights)
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
            ema.update_parameters(model)
            total += loss.item() * len(idx)
        schedule.step()
        if stop_epoch is not None:
            if on_epoch is not None:
                on_epoch(epoch, stop_epoch, total / len(order), float("nan"), float("nan"))
            if epoch == stop_epoch:
                best_state, best_epoch = copy.deepcopy(ema.module.state_dict()), epoch
                break
            continue
        val_loss, val_pred = _evaluate(ema, forward, val_idx, labels, weights, cfg.batch_size)
        val_acc = float((val_pred == frames.labels[val_idx]).mean())
        history.append({"epoch": epoch, "train_loss": total / len(order), "val_loss": val_loss,
                        "val_accuracy": val_acc})
        if on_epoch is not None:
            on_epoch(epoch, epochs, total / len(order), val_loss, val_acc)
        if val_loss < best_loss:
            best_loss, best_epoch = val_loss, epoch
            best_state = copy.deepcopy(ema.module.state_dict())
        elif epoch - best_epoch >= cfg.patience:
            break
    assert best_state is not None
    model.load_state_dict(best_state)
    model = model.cpu().eval()
    if stop_epoch is not None:
        return Trained(model, mean_rgb, std_rgb, best_epoch, best_epoch, history,
                       np.zeros(0, np.int64), np.zeros(0, np.int64))
    _, val_pred = _evaluate(model, forward, val_idx, labels, weights, cfg.batch_size)
    return Trained(model, mean_rgb, std_rgb, best_epoch, len(history), history, val_pred,
                   frames.labels[val_idx])


def _evaluate(model: nn.Module,
              forward: Callable[[nn.Module, np.ndarray, bool], torch.Tensor],
              idx: np.ndarray, labels: torch.Tensor, weights: torch.Tensor,
              batch: int) -> tuple[float, np.ndarray]:
    model.eval()
    losses, preds = [], []
    with torch.no_grad():
        for start in range(0, len(idx), batch):
            part = idx[start:start + batch]
            logits = forward(model, part, False)
            target = labels[part].to(logits.device)
            losses.append(F.cross_entropy(logits, target,
                                          weight=weights.to(logits.device)).item())
            preds.append(logits.argmax(dim=1).cpu().numpy())
    sizes = [len(idx[s:s + batch]) for s in range(0, len(idx), batch)]
    return float(np.average(losses, weights=sizes)), np.concatenate(preds)


def confusion(true: np.ndarray, pred: np.ndarray, k: int) -> np.ndarray:
    """Rows: true context; columns: predicted."""
    out = np.zeros((k, k), dtype=np.int64)
    np.add.at(out, (true, pred), 1)
    return out
