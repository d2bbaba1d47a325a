"""SyncBatchNorm2d over 2 gloo processes, each with half a batch, equals nn.BatchNorm2d on the whole batch."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from torch import nn

from dsops.models.blocks import BN_EPS, BN_MOMENTUM, Conv
from dsops.train.sync_bn import SyncBatchNorm2d, convert_sync_batchnorm, revert_sync_batchnorm
from tests.train.test_trainer import _free_port

C = 6
_DIMS = (0, 2, 3)  # the axes BatchNorm reduces over: all but channels
# name -> (bf16 autocast + channels_last, momentum, rank 0 takes rows [0, split) of the 16, rank 1 the rest)
CASES = {"fp32": (False, BN_MOMENTUM, 8), "bf16_channels_last": (True, BN_MOMENTUM, 8),
         "uneven_cumulative": (False, None, 11)}
WEIGHT, BIAS = torch.linspace(0.5, 2.0, C), torch.linspace(-1.0, 1.0, C)  # non-trivial affine parameters


def _layer(case: str) -> nn.BatchNorm2d:
    bn = nn.BatchNorm2d(C, eps=BN_EPS, momentum=CASES[case][1])
    with torch.no_grad():
        bn.weight.copy_(WEIGHT), bn.bias.copy_(BIAS)
    return bn


def _batches(case: str) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Two steps of (activations, upstream gradient); an offset mean so E[x^2] - E[x]^2 would show cancellation."""
    g = torch.Generator().manual_seed(len(case))
    return [(torch.randn(16, C, 5, 7, generator=g) * 3 + 20, torch.randn(16, C, 5, 7, generator=g))
            for _ in range(2)]


def _steps(bn: nn.BatchNorm2d, case: str, rows: slice, scale: float) -> list[dict]:
    """Train-mode forward + backward of each batch's ``rows``; the loss is this share of sum(y * g) times ``scale``
    (the trainer's world-size factor), and gradients come back divided by it (DDP's average)."""
    low = CASES[case][0]
    out = []
    for x, g in _batches(case):
        x = x[rows].clone()
        if low:
            x = x.bfloat16().contiguous(memory_format=torch.channels_last)
        x.requires_grad_(True)
        bn.zero_grad()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=low):
            y = bn(x)
        ((y.float() * g[rows]).sum() * scale).backward()
        grads = torch.cat([bn.weight.grad, bn.bias.grad])
        if torch.distributed.is_initialized():
            torch.distributed.all_reduce(grads)
        out.append({"y": y.detach().float(), "dx": x.grad.float() / scale, "dwb": grads / scale,
                    "channels_last": y.is_contiguous(memory_format=torch.channels_last), "dtype": y.dtype})
    out.append({k: v.clone() for k, v in bn.state_dict().items()})
    return out


def _worker(rank: int, world: int, port: int, folder: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    torch.distributed.init_process_group("gloo", rank=rank, world_size=world)
    try:
        results = {}
        for case, (_, _, split) in CASES.items():
            rows = slice(0, split) if rank == 0 else slice(split, 16)
            results[case] = _steps(convert_sync_batchnorm(_layer(case)), case, rows, world)
        torch.save(results, Path(folder) / f"rank{rank}.pt")
    finally:
        torch.distributed.destroy_process_group()


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory) -> list[dict]:
    import torch.multiprocessing as mp

    folder = tmp_path_factory.mktemp("sync_bn")
    mp.spawn(_worker, args=(2, _free_port(), str(folder)), nprocs=2, join=True)
    return [torch.load(folder / f"rank{r}.pt", weights_only=True) for r in range(2)]


def _reference(case: str) -> list[dict]:
    return _steps(_layer(case), case, slice(0, 16), 1.0)


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    """Largest difference relative to the reference's largest magnitude (elementwise ratios blow up near 0)."""
    return ((a - b).abs().max() / b.abs().max()).item()


def _exact(case: str, step: int) -> dict:
    """Train-mode BatchNorm of the whole batch in float64, from the inputs as the layer sees them (bf16-rounded)."""
    x, g = _batches(case)[step]
    dtype = torch.bfloat16 if CASES[case][0] else torch.float32
    x, dy = x.to(dtype).double(), g.to(dtype).double()
    mean, var = x.mean(_DIMS, keepdim=True), x.var(_DIMS, unbiased=False, keepdim=True)
    w, inv = WEIGHT.double().view(1, -1, 1, 1), torch.rsqrt(var + BN_EPS)
    x_hat = (x - mean) * inv
    return {"y": x_hat * w + BIAS.double().view(1, -1, 1, 1),
            "dx": w * inv * (dy - dy.mean(_DIMS, keepdim=True) - x_hat * (dy * x_hat).mean(_DIMS, keepdim=True)),
            "db": dy.sum(_DIMS)}


# fp32: only the summation order differs from torch's kernel (measured <= 2.2e-7 on outputs and input gradients,
# <= 7e-7 on the 280-term weight-gradient sums, 1.6e-7 on running statistics). bf16: outputs and input gradients
# are the float64 values rounded once (measured: 1 element of 3360 one bf16 step off), while torch's own bf16 CPU
# backward is up to ~1 bf16 step (2^-8) off in a third of the elements, so it is compared at 2^-7; torch also rounds
# its bias gradient to bf16, which is why bias gradients are compared with the exact sum(dy).
FP32_RTOL = 2e-6
BF16_STEP = 2 ** -8


@pytest.mark.parametrize("case", list(CASES))
def test_two_ranks_equal_one_batchnorm_on_the_whole_batch(two_ranks, case):
    low = CASES[case][0]
    ref = _reference(case)
    ranks = [r[case] for r in two_ranks]
    for step, want in enumerate(ref[:-1]):
        got = [r[step] for r in ranks]
        exact = _exact(case, step)
        assert all(g["dtype"] == want["dtype"] and g["channels_last"] == want["channels_last"] for g in got)
        for key in ("y", "dx"):
            whole = torch.cat([got[0][key], got[1][key]])
            assert _rel(whole, want[key]) <= (2 * BF16_STEP if low else FP32_RTOL), (case, step, key)
            if low:  # at most one bf16 step from the exact value, element by element
                assert ((whole - exact[key]).abs() <= BF16_STEP * exact[key].abs() + 1e-6).all(), (case, step, key)
        # DDP averages the local weight / bias gradients of the world-size-scaled loss: the 1-process ones
        want_dwb = torch.cat([want["dwb"][:C], exact["db"].float()])
        assert _rel(got[0]["dwb"], want_dwb) <= FP32_RTOL, (case, step)
        assert torch.equal(got[0]["dwb"], got[1]["dwb"])
    want = ref[-1]
    for got in (ranks[0][-1], ranks[1][-1]):
        assert list(got) == list(want)
        for key in ("running_mean", "running_var"):
            assert _rel(got[key], want[key]) <= FP32_RTOL, (case, key)
        assert got["num_batches_tracked"] == want["num_batches_tracked"] == 2


def test_without_a_process_group_and_in_eval_it_is_batchnorm():
    torch.manual_seed(0)
    plain = nn.BatchNorm2d(C, eps=BN_EPS, momentum=BN_MOMENTUM)
    sync = SyncBatchNorm2d(C, eps=BN_EPS, momentum=BN_MOMENTUM)
    sync.load_state_dict(plain.state_dict())
    x = torch.randn(4, C, 5, 5) * 2 + 1
    assert torch.equal(sync(x), plain(x))  # training, world of one: torch's own kernel
    assert all(torch.equal(a, b) for a, b in zip(sync.state_dict().values(), plain.state_dict().values()))
    sync.eval(), plain.eval()
    assert torch.equal(sync(x), plain(x))


def test_convert_and_revert_keep_parameters_buffers_and_keys():
    model = nn.Sequential(Conv(3, 8, 3), Conv(8, C, 1)).train(False)
    keys = list(model.state_dict())
    weight, running_var = model[0].bn.weight, model[0].bn.running_var
    sync = convert_sync_batchnorm(model)
    assert [type(m.bn) for m in sync] == [SyncBatchNorm2d] * 2 and list(sync.state_dict()) == keys
    assert sync[0].bn.weight is weight and sync[0].bn.running_var is running_var and not sync[0].bn.training
    assert (sync[0].bn.eps, sync[0].bn.momentum) == (BN_EPS, BN_MOMENTUM)
    plain = revert_sync_batchnorm(sync)
    assert [type(m.bn) for m in plain] == [nn.BatchNorm2d] * 2 and plain[0].bn.weight is weight
    assert type(convert_sync_batchnorm(nn.BatchNorm2d(4))) is SyncBatchNorm2d
