"""torchrun integration: read the rank environment, pick the backend, and a few collective helpers.

``torchrun --nproc_per_node N -m dsops train ...`` sets RANK / WORLD_SIZE / LOCAL_RANK / LOCAL_WORLD_SIZE; a plain
run has none and trains in one process. NCCL on CUDA, gloo on CPU (which is how the equivalence test runs on a laptop).

On CUDA each process binds its GPU (``set_device``) *before* the process group starts, so NCCL's communicator and
every later allocation (the loader's pin thread too) land on that GPU and not on GPU 0. The GPU is ``cuda:LOCAL_RANK``
when the process sees all of its node's GPUs (torchrun), and ``cuda:0`` when it sees exactly one (SLURM
``--gpus-per-task=1``, or ``CUDA_VISIBLE_DEVICES`` set per process).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta

import torch
import torch.distributed as dist

from dsops.core.errors import UsageError


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1  # processes on this node (torchrun's LOCAL_WORLD_SIZE): they share its cores and RAM

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world > 1


def init_distributed(device: torch.device, timeout_s: float = 3600.0) -> tuple[DistInfo, torch.device]:
    """-> (this process's place in the job, the device it trains on). Binds the GPU, then joins the group.

    ``timeout_s`` bounds every collective, barriers included: rank 0 validates and saves while the others wait in
    a barrier, so it must exceed the longest validation + checkpoint write (NCCL's default is 10 minutes)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        if device.type == "cuda":
            device = torch.device("cuda", device.index if device.index is not None else torch.cuda.current_device())
            torch.cuda.set_device(device)
        return DistInfo(), device
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    info = DistInfo(int(os.environ["RANK"]), world, local_rank, int(os.environ.get("LOCAL_WORLD_SIZE", str(world))))
    if device.type == "cuda":
        device = torch.device("cuda", local_gpu(local_rank, torch.cuda.device_count()))
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", timeout=timedelta(seconds=timeout_s))
    return info, device


def local_gpu(local_rank: int, visible: int) -> int:
    """The index of this process's GPU among the ``visible`` ones."""
    if visible == 1:
        return 0  # one GPU per process (SLURM --gpus-per-task=1, CUDA_VISIBLE_DEVICES per rank): whatever its rank
    if local_rank < visible:
        return local_rank
    raise UsageError(f"LOCAL_RANK {local_rank} but this process sees {visible} GPUs",
                     fix="start at most one process per visible GPU (torchrun --nproc-per-node <= GPUs per node), "
                         "or give each process exactly one GPU")


def barrier(info: DistInfo) -> None:
    if info.enabled:
        dist.barrier()


def all_reduce_sum(t: torch.Tensor, info: DistInfo) -> torch.Tensor:
    """Sum over ranks (no autograd: used for normalisers and logged values)."""
    if info.enabled:
        t = t.detach().clone()
        dist.all_reduce(t)
    return t


def broadcast_object(obj, info: DistInfo):
    if not info.enabled:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def cleanup(info: DistInfo) -> None:
    if info.enabled and dist.is_initialized():
        dist.destroy_process_group()
