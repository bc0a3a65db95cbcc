"""Torch runtime helpers: tensors without copies, thread limits that restore."""

import warnings

import numpy as np
import torch

from gensss.runtime import SMALL_ELEMS, as_tensor, limit_threads, threads_for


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
