"""The training loop of every registered method: seeded, resumable, logged, DDP.

A method is any module of :data:`radioguide.learn.registry.METHODS` (the interface is in
:mod:`radioguide.learn.method`); one with an ``adversary`` (SADepth) gets a second optimiser
and a second phase per step.

- ``max_steps`` and ``max_seconds`` (a wall-clock budget) end a run early.
- Checkpoints (``OUT/last.pt``) are written atomically every ``checkpoint_every`` steps and at
  the end; ``resume=True`` continues from ``last.pt`` at the same step, batch order included
  (the sampler is seeded per epoch, finished batches of the epoch are skipped).
- A non-finite loss stops training with :class:`~radioguide.errors.TrainingError`; the last
  good checkpoint is left as it was.
- Several processes (``torchrun --nproc-per-node N``): PyTorch DDP with NCCL on CUDA, gloo on
  the CPU; each rank reads its share of the data (``DistributedSampler``); rank 0 writes.
- AMP (float16 autocast with a gradient scaler) on CUDA when ``amp`` is set.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import distributed, nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from radioguide.errors import ConfigError, TrainingError
from radioguide.learn.batch import StereoBatch, collate_stereo
from radioguide.learn.checkpoint import load_checkpoint, save_checkpoint
from radioguide.learn.config import TrainConfig, build_dataset
from radioguide.learn.registry import LOG_COLUMNS, build_method, method_spec
from radioguide.utils.atomic import atomic_path
from radioguide.utils.jsonio import write_json_atomic

__all__ = ["TrainResult", "pick_device", "train"]

_LOG_FIELDS = ("step", "epoch", "lr", "seconds", *LOG_COLUMNS)


@dataclass(frozen=True)
class TrainResult:
    """What a run did."""

    steps: int
    epochs: int
    first_loss: float
    last_loss: float
    checkpoint: Path
    seconds: float


def pick_device(name: str) -> torch.device:
    """``auto`` (CUDA when present), ``cpu``, ``cuda`` or ``cuda:N``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} asked for but CUDA is not available")
    return torch.device(name)


class _Step(nn.Module):
    """Wraps a method so DDP sees each training phase as one forward."""

    def __init__(self, method: nn.Module) -> None:
        super().__init__()
        self.method: Any = method  # a registry method: its losses are its own
        self.parts: dict[str, float] = {}
        self.reconstructions: list[torch.Tensor] = []

    def forward(self, batch: StereoBatch, phase: str, generator: torch.Generator | None
                ) -> torch.Tensor:
        if phase == "adversary":
            return self.method.adversary_loss(batch, self.reconstructions)
        terms = self.method.loss(batch, generator)
        self.parts, self.reconstructions = terms.parts, terms.reconstructions
        return terms.total


def _distributed() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        distributed.init_process_group(backend)
    rank = distributed.get_rank() if world > 1 else 0
    return world, rank, int(os.environ.get("LOCAL_RANK", "0"))


def _seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)


def train(config: TrainConfig, resume: bool = False,
          progress: Callable[[int, int, dict[str, float]], None] | None = None) -> TrainResult:
    """Train the configured method.

    Args:
        config: The run.
        resume: Continue from ``OUT/last.pt`` (an error if there is none).
        progress: Optional ``callback(step, total_steps, parts)`` after every step (rank 0).

    Returns:
        Steps done, first and last loss, the checkpoint written.

    Raises:
        TrainingError: On a non-finite loss (the last good checkpoint stays).
        ConfigError, DataError: On a bad configuration or dataset.
    """
    world, rank, local_rank = _distributed()
    device = pick_device(config.device)
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
    _seed_everything(config.seed)
    out = Path(config.out)
    ckpt_path = out / "last.pt"
    size = (config.height, config.width)
    dataset = build_dataset(config.data, size, train=True, seed=config.seed)
    options = dict(config.model)
    if method_spec(config.method).sized_by_data:
        options.update(height=config.height, width=config.width, stereo=config.data.stereo)
    method = build_method(config.method, **options).to(device)
    collate = getattr(method, "collate", collate_stereo)
    adversary: nn.Module | None = getattr(method, "adversary", None)
    use_amp = config.amp and device.type == "cuda"
    optims = _Optimisers.for_method(method, adversary, config, use_amp, device.type)
    step, epoch, batch_in_epoch = 0, 0, 0
    generator_state = None
    if resume:
        step, epoch, batch_in_epoch, generator_state = _resume(ckpt_path, method, optims)
    step_module = _Step(method)
    wrapper: nn.Module = step_module
    if world > 1:
        wrapper = DistributedDataParallel(
            step_module, device_ids=[device.index] if device.type == "cuda" else None,
            find_unused_parameters=adversary is not None)
    steps_per_epoch = math.ceil(len(dataset) / world / config.batch_size)
    total = config.max_steps or steps_per_epoch * config.epochs
    total = min(total, steps_per_epoch * config.epochs)
    logger = _Logger(out, config, step if resume else None) if rank == 0 else None
    generator = torch.Generator(device=device).manual_seed(config.seed + 7919 * rank)
    if generator_state is not None and world == 1:
        generator.set_state(generator_state)
    first_loss = last_loss = float("nan")
    t0 = time.perf_counter()
    method.train()
    while step < total and epoch < config.epochs:
        if world > 1:
            sampler: Any = DistributedSampler(dataset, world, rank, shuffle=True,
                                              seed=config.seed, drop_last=False)
            sampler.set_epoch(epoch)
        else:
            sampler = RandomSampler(dataset,
                                    generator=torch.Generator().manual_seed(config.seed + epoch))
        dataset.epoch = epoch
        order = list(sampler)  # this epoch's order; a resumed epoch skips its finished batches
        n_batches = math.ceil(len(order) / config.batch_size)
        loader = DataLoader(dataset, config.batch_size,
                            sampler=order[batch_in_epoch * config.batch_size:],
                            num_workers=config.num_workers, collate_fn=collate,
                            pin_memory=device.type == "cuda")
        for i, batch in enumerate(loader, start=batch_in_epoch):
            try:
                parts = optims.update(wrapper, step_module, batch.to(device), generator)
            except TrainingError as exc:
                raise TrainingError(f"{exc} at step {step + 1}; training stopped, the last "
                                    f"good checkpoint is kept"
                                    f"{f' ({ckpt_path})' if ckpt_path.is_file() else ''}"
                                    ) from None
            step += 1
            batch_in_epoch = i + 1
            last_loss = parts["total"]
            first_loss = last_loss if step == 1 or math.isnan(first_loss) else first_loss
            if logger is not None:
                if step % config.log_every == 0 or step == total:
                    logger.log(step, epoch, optims.net.param_groups[0]["lr"],
                               time.perf_counter() - t0, parts)
                if progress is not None:
                    progress(step, total, parts)
            if rank == 0 and (step % config.checkpoint_every == 0 or step == total):
                _save(ckpt_path, method, optims, step, epoch, batch_in_epoch, config, generator)
            if step >= total or _out_of_time(config, t0, world, device):
                total = step
                break
        if batch_in_epoch >= n_batches:
            epoch += 1
            batch_in_epoch = 0
            for sch in optims.schedulers:
                sch.step()
    if rank == 0:
        _save(ckpt_path, method, optims, step, epoch, batch_in_epoch, config, generator)
        if logger is not None:
            logger.close()
    if world > 1:
        distributed.barrier()
    return TrainResult(step, epoch, first_loss, last_loss, ckpt_path,
                       time.perf_counter() - t0)


def _step_of(row: dict[str, str]) -> int:
    """A log row's step (unreadable: past every step)."""
    try:
        return int(row.get("step") or "")
    except ValueError:
        return 2**62


@dataclass
class _Optimisers:
    """The optimisers of a run.

    Adam for the network (and one for an adversary), their learning-rate schedules and the AMP
    loss scaler.
    """

    net: torch.optim.Optimizer
    adversary: torch.optim.Optimizer | None
    schedulers: list[torch.optim.lr_scheduler.MultiStepLR]
    scaler: torch.amp.GradScaler
    use_amp: bool
    device_type: str

    @classmethod
    def for_method(cls, method: nn.Module, adversary: nn.Module | None, config: TrainConfig,
                   use_amp: bool, device_type: str) -> _Optimisers:
        adversary_ids = ({id(p) for p in adversary.parameters()} if adversary is not None
                         else set())
        net = torch.optim.Adam([p for p in method.parameters() if id(p) not in adversary_ids],
                               lr=config.lr)
        d_net = (torch.optim.Adam(adversary.parameters(), lr=config.lr)
                 if adversary is not None else None)
        schedulers = [torch.optim.lr_scheduler.MultiStepLR(o, [config.lr_drop_epoch],
                                                           config.lr_drop_factor)
                      for o in (net, d_net) if o is not None]
        return cls(net, d_net, schedulers, torch.amp.GradScaler("cuda", enabled=use_amp),
                   use_amp, device_type)

    def update(self, wrapper: nn.Module, step_module: _Step, batch: StereoBatch,
               generator: torch.Generator) -> dict[str, float]:
        """One training step on a batch (and the adversary's); the loss terms.

        Raises:
            TrainingError: On a non-finite loss (nothing updated).
        """
        with torch.autocast(self.device_type, dtype=torch.float16, enabled=self.use_amp):
            loss = wrapper(batch, "generator", generator)
        if not torch.isfinite(loss.detach()).all():
            raise TrainingError(f"the loss became {float(loss.detach()):.4g}")
        self.net.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        self.scaler.step(self.net)
        parts = dict(step_module.parts)
        if self.adversary is not None:
            self.adversary.zero_grad(set_to_none=True)
            with torch.autocast(self.device_type, dtype=torch.float16, enabled=self.use_amp):
                d_loss = wrapper(batch, "adversary", None)
            self.scaler.scale(d_loss).backward()
            self.scaler.step(self.adversary)
            parts["discriminator"] = float(d_loss.detach())
        self.scaler.update()
        return parts

    def state(self) -> dict[str, Any]:
        """What a checkpoint keeps of them."""
        state: dict[str, Any] = {"optimiser": self.net.state_dict(),
                                 "schedulers": [s.state_dict() for s in self.schedulers]}
        if self.adversary is not None:
            state["d_optimiser"] = self.adversary.state_dict()
        return state

    def load(self, ckpt: dict[str, Any]) -> None:
        """Their state from a checkpoint."""
        self.net.load_state_dict(ckpt["optimiser"])
        if self.adversary is not None:
            self.adversary.load_state_dict(ckpt["d_optimiser"])
        for sch, state in zip(self.schedulers, ckpt["schedulers"], strict=True):
            sch.load_state_dict(state)


def _resume(ckpt_path: Path, method: nn.Module, optims: _Optimisers
            ) -> tuple[int, int, int, torch.Tensor | None]:
    """Load a run's last checkpoint: its step, epoch, batch in the epoch and generator state.

    Raises:
        ConfigError: Without a checkpoint, or with one of another method.
    """
    if not ckpt_path.is_file():
        raise ConfigError(f"--resume: no checkpoint at {ckpt_path}")
    ckpt = load_checkpoint(ckpt_path)
    name = getattr(method, "name", "")
    if ckpt["method"] != name:
        raise ConfigError(f"{ckpt_path} holds a {ckpt['method']} run, not {name}")
    method.load_state_dict(ckpt["model"])
    optims.load(ckpt)
    return ckpt["step"], ckpt["epoch"], ckpt["batch_in_epoch"], ckpt.get("generator")


def _out_of_time(config: TrainConfig, t0: float, world: int, device: torch.device) -> bool:
    """Whether the time budget is spent (on any rank: every rank stops at the same step)."""
    out_of_time = config.max_seconds is not None and time.perf_counter() - t0 >= config.max_seconds
    if world > 1:
        flag = torch.tensor([float(out_of_time)], device=device)
        distributed.all_reduce(flag)
        out_of_time = bool(flag.item() > 0)
    return out_of_time


def _save(path: Path, method: nn.Module, optims: _Optimisers, step: int, epoch: int,
          batch_in_epoch: int, config: TrainConfig, generator: torch.Generator) -> None:
    extra: dict[str, Any] = {
        "generator": generator.get_state(), **optims.state(),
        "step": step, "epoch": epoch, "batch_in_epoch": batch_in_epoch,
        "train_config": _plain(config.to_dict())}
    save_checkpoint(path, method, **extra)


def _plain(value: Any) -> Any:
    """Only the types ``weights_only`` loading accepts."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value if isinstance(value, int | float | str | bool | type(None)) else str(value)


class _Logger:
    """``OUT/log.csv`` and TensorBoard scalars under ``OUT/tensorboard``.

    On resume from step S, rows and events after S (logged after the last checkpoint by a run
    that was killed) are dropped first, so no step is logged twice.
    """

    def __init__(self, out: Path, config: TrainConfig, resume_step: int | None) -> None:
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "config.json", _plain(config.to_dict()))
        path = out / "log.csv"
        kept: list[dict[str, str]] = []
        if resume_step is not None and path.is_file():
            with path.open(newline="") as fh:
                kept = [r for r in csv.DictReader(fh)
                        if None not in r.values() and _step_of(r) <= resume_step]
        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=_LOG_FIELDS)
            writer.writeheader()
            writer.writerows(kept)
        self.file = path.open("a", newline="")
        self.csv = csv.DictWriter(self.file, fieldnames=_LOG_FIELDS)
        from torch.utils.tensorboard import SummaryWriter

        self.tb = SummaryWriter(str(out / "tensorboard"),
                                purge_step=None if resume_step is None else resume_step + 1)

    def log(self, step: int, epoch: int, lr: float, seconds: float, parts: dict[str, float]
            ) -> None:
        row = {"step": step, "epoch": epoch, "lr": lr, "seconds": round(seconds, 3)}
        for key, value in parts.items():
            name = "lr_loss" if key == "lr" else key
            row[name] = value
            self.tb.add_scalar(f"loss/{key}", value, step)
        self.tb.add_scalar("lr", lr, step)
        self.csv.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()
        self.tb.close()
