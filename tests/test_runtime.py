"""Torch runtime helpers: tensors without copies, thread limits that restore."""

import warnings

import numpy as np
import torch

from gensss.runtime import SMALL_ELEMS, as_tensor, limit_threads, tbmm, threads_for


def test_as_tensor_shares_memory_and_converts():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    t = as_tensor(a)
    assert t.dtype == torch.float32 and np.shares_memory(t.numpy(), a)
    assert as_tensor(t) is t
    assert as_tensor(np.arange(3)).dtype == torch.float64          # integers become floats
    assert as_tensor(a, dtype=torch.float64).dtype == torch.float64


def test_as_tensor_read_only_without_warning():
    a = np.ones((4, 4))
    a.flags.writeable = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = as_tensor(a)
    assert np.shares_memory(t.numpy(), a)


def test_limit_threads_restores():
    before = torch.get_num_threads()
    with limit_threads(1, blas=True):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with limit_threads(None):
        assert torch.get_num_threads() == before
    with threads_for(SMALL_ELEMS - 1):
        assert torch.get_num_threads() == 1
    with threads_for(SMALL_ELEMS):
        assert torch.get_num_threads() == before


def test_tbmm_is_the_transposed_batched_product():
    # Against torch.bmm: same BLAS-level product, other summation order, so agreement to
    # 1e-13 of the float64 result's scale (1e-5 in float32), for strided and read-only
    # inputs (numpy views of torch memory), and through torch.bmm where autograd is on.
    g = torch.Generator().manual_seed(0)
    a = torch.rand(3, 50, 9, generator=g, dtype=torch.float64)
    b = torch.rand(3, 40, 50, generator=g, dtype=torch.float64).transpose(1, 2)  # strided
    ref = torch.bmm(a.transpose(1, 2), b)
    out = tbmm(a, b)
    assert out.shape == (3, 9, 40) and out.dtype == torch.float64
    assert float((out - ref).abs().max()) <= 1e-13 * float(ref.abs().max())
    ro = np.array(b.numpy())
    ro.flags.writeable = False
    assert torch.allclose(tbmm(a, as_tensor(ro)), ref, rtol=0, atol=1e-13 * float(ref.max()))
    a32, b32 = a.float(), b.float()
    assert tbmm(a32, b32).dtype == torch.float32
    assert torch.allclose(tbmm(a32, b32), ref.float(), rtol=1e-5, atol=0)
    w = a.clone().requires_grad_(True)
    tbmm(w, b).sum().backward()  # the torch path: the gradient is b's row sums, per batch
    assert torch.allclose(w.grad, b.sum(2, keepdim=True).expand_as(w))


def test_mul_pow2_is_exact_where_2_to_the_e_is_no_number_of_the_dtype():
    from gensss.runtime import mul_pow2

    x = torch.tensor([1.5e-40, 3.0e-39, 1.0e-38], dtype=torch.float32)   # subnormal / tiny
    assert torch.isinf(torch.tensor(2.0 ** 133, dtype=torch.float32))     # the naive factor
    y = mul_pow2(x, 133)
    assert torch.isfinite(y).all() and y.dtype == torch.float32
    assert torch.equal(mul_pow2(y, -133), x)                               # exact both ways
    np.testing.assert_array_equal(y.numpy(), np.ldexp(x.numpy(), 133))
    z = torch.tensor([2.0 ** -1070], dtype=torch.float64)
    assert mul_pow2(z, 1074).item() == 16.0 and z.item() == 2.0 ** -1070   # a copy
    w = torch.ones(3)
    assert mul_pow2(w, 3, inplace=True) is w and (w == 8).all()
