"""Shared fixtures: small data sets, scales and Mitsuba variants."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("GENSSS_SCALE", "smoke")
os.environ.setdefault("MPLBACKEND", "Agg")

from gensss_testing import make_data  # noqa: E402


@pytest.fixture
def small():
    return make_data()


@pytest.fixture(params=[np.float32, np.float64], ids=["f32", "f64"])
def small_any_dtype(request):
    return make_data(dtype=request.param)
