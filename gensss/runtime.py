"""Torch runtime helpers shared by every module that computes with torch: tensors from
numpy without copies, how many threads an operation runs on, a product torch's CPU BLAS
runs slowly, and exact scaling by powers of two.

Kept apart from the factorization (:mod:`gensss.factor`) so that the fit, the
transformations, the synthetic-data builder and the experiments share one thread policy.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any

import numpy as np
import torch

__all__ = ["SMALL_ELEMS", "as_tensor", "limit_threads", "threads_for", "tbmm", "mul_pow2"]

#: Below this many elements per operation, one thread is faster: the parallel region's
#: start-up and barrier cost more than the work (5x on a loaded 2-core machine, measured).
SMALL_ELEMS = 1 << 20


@contextlib.contextmanager
def limit_threads(n: int | None, *, blas: bool = False):
    """Run torch (and with ``blas=True`` also numpy's BLAS, via threadpoolctl) on ``n``
    threads inside the block; ``n=None`` leaves them as they are."""
    if not n:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        if blas:
            from threadpoolctl import threadpool_limits
            with threadpool_limits(int(n)):
                yield
        else:
            yield
    finally:
        torch.set_num_threads(old)


def threads_for(n_elems: int, *, blas: bool = False):
    """Run torch ops (and BLAS with ``blas=True``) on one thread when each operation touches
    few elements."""
    return limit_threads(1 if n_elems < SMALL_ELEMS else None, blas=blas)


def as_tensor(a: Any, device: Any = None, dtype: torch.dtype | None = None) -> torch.Tensor:
    """numpy or torch -> torch on ``device`` without a copy where possible.

    Read-only arrays (memory-mapped data) are wrapped without a copy too: gensss never writes
    into a tensor it did not allocate, so torch's warning about non-writable arrays does not
    apply and is silenced here, and only here."""
    if isinstance(a, torch.Tensor):
        t = a
    else:
        arr = np.ascontiguousarray(a)
        if arr.flags.writeable:
            t = torch.from_numpy(arr)
        else:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="The given NumPy array is not "
                                        "writable", category=UserWarning)
                t = torch.from_numpy(arr)
    if dtype is not None and t.dtype != dtype:
        t = t.to(dtype)
    if not t.is_floating_point():
        t = t.to(torch.float64)
    return t.to(device) if device is not None else t


def tbmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``aᵀ b`` batched over the leading axis: (B, N, r), (B, N, D) -> (B, r, D).

    On the CPU through numpy's BLAS on views of the same memory (no copy): torch's MKL ran
    this product at half numpy's speed or less (``Y Hᵀ``, the sweep's other product, it runs
    as fast as numpy, so that one stays in torch). For NMF's ``Wᵀ Y`` (3 x 5104 x 361 data by
    rank 6, one thread, AMD EPYC, ``bench/products.py``): ``torch.bmm(Y.mT, W)`` (its
    transpose, what the NMF computed before) 31.1 ms, ``torch.bmm(W.mT, Y)`` 17.3 ms, this
    8.8 ms. Elsewhere (a GPU), and where autograd is on, ``torch.bmm``.
    """
    if a.device.type == "cpu" and b.device.type == "cpu" and a.dtype == b.dtype \
            and not (a.requires_grad or b.requires_grad):
        return torch.from_numpy(np.matmul(a.numpy().transpose(0, 2, 1), b.numpy()))
    return torch.bmm(a.transpose(1, 2), b)


def mul_pow2(t: torch.Tensor, e: int, *, inplace: bool = False) -> torch.Tensor:
    """``t * 2**e``, exact unless a result leaves the dtype's normal range: in two steps,
    since 2**e alone may not be a number of ``t``'s dtype (a Python float becomes one: 2**133
    is inf in float32, 2**1074 in float64); ``torch.ldexp`` forms 2**e in the dtype too.
    ``inplace`` scales ``t`` itself, else a copy."""
    half = int(e) // 2
    t = t.mul_(2.0 ** half) if inplace else t * 2.0 ** half
    return t.mul_(2.0 ** (int(e) - half))
