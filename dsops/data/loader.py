"""The training loader: epoch-seeded shuffling (the same order on 1 process or N DDP ranks), seeded workers."""
from __future__ import annotations

import os
import random

import numpy as np
import torch
from torch.utils.data import DataLoader, Sampler

from dsops.data.dataset import DetectionDataset, collate


class EpochSampler(Sampler[int]):
    """Shuffles with ``(seed, epoch)``; with ``world > 1`` each rank takes every ``world``-th index of one permutation.

    Unlike ``DistributedSampler`` the per-rank slices of consecutive global batches interleave, so rank r of N
    processes with batch B/N sees exactly the r-th share of what one process with batch B sees.
    """

    def __init__(self, n: int, *, shuffle: bool, seed: int, batch: int, rank: int = 0, world: int = 1,
                 drop_last: bool = False):
        self.n, self.shuffle, self.seed, self.batch = n, shuffle, seed, batch  # batch: per rank
        self.rank, self.world, self.drop_last, self.epoch = rank, world, drop_last, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _global_order(self) -> list[int]:
        if not self.shuffle:
            order = list(range(self.n))
        else:
            g = torch.Generator().manual_seed(self.seed + 1_000_003 * self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        gb = self.batch * self.world
        if self.drop_last:
            order = order[: len(order) // gb * gb]
        elif self.world > 1 and len(order) % gb:  # pad with repeats so every rank gets full, aligned batches
            pad = gb - len(order) % gb
            order += (order * (pad // len(order) + 1))[:pad]  # cyclic: a split smaller than the pad still fills it
        return order

    def __iter__(self):
        order, gb = self._global_order(), self.batch * self.world
        for start in range(0, len(order), gb):
            chunk = order[start:start + gb]
            yield from chunk[self.rank * self.batch:(self.rank + 1) * self.batch]

    def __len__(self) -> int:
        order, gb = self._global_order(), self.batch * self.world
        full, rest = divmod(len(order), gb)
        return full * self.batch + min(max(rest - self.rank * self.batch, 0), self.batch)


def _worker_init(worker_id: int) -> None:
    # torch seeds each worker with base_seed + worker_id (base_seed drawn per epoch from the loader's generator);
    # python and numpy are not reseeded by torch, and albumentations keeps its own generators (reseeded per item).
    seed = torch.initial_seed() % 2 ** 32
    random.seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(1)  # a worker does image work; the main process owns the cores for the network


def build_loader(dataset: DetectionDataset, *, batch: int, workers: int, shuffle: bool, seed: int,
                 rank: int = 0, world: int = 1, drop_last: bool = False, pin_memory: bool = False) -> DataLoader:
    """``pin_memory``: only for a CUDA run (page-locked batches copy to the GPU asynchronously); the pin thread uses
    the current CUDA device, so the trainer binds its GPU before it builds the loader."""
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    sampler = EpochSampler(len(dataset), shuffle=shuffle, seed=seed, batch=batch, rank=rank, world=world,
                           drop_last=drop_last)
    return DataLoader(dataset, batch_size=batch, sampler=sampler, num_workers=workers, collate_fn=collate,
                      worker_init_fn=_worker_init if workers else None, persistent_workers=False,
                      generator=torch.Generator().manual_seed(seed), pin_memory=pin_memory,
                      prefetch_factor=4 if workers else None)
