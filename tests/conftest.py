"""Shared fixtures: small data sets, scales and Mitsuba variants."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("GENSSS_SCALE", "smoke")
os.environ.setdefault("MPLBACKEND", "Agg")

from gensss_testing import make_data  # noqa: E402


def pytest_collection_modifyitems(config, items):
    """The files that build books run first: the smoke book executes every chapter in kernels
    of its own for about two minutes, and under pytest-xdist (``make test``, ``--dist
    loadfile --no-loadscope-reorder``: whole files, in this order) the other worker runs the
    rest meanwhile. xdist's default order, the files with the most tests first, had handed it
    out last, and one worker ran it for 70 s after the other had finished."""
    items.sort(key=lambda item: item.get_closest_marker("book") is None)  # a stable sort


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory):
    """One result cache for the smoke-scale experiment tests and the smoke book build.

    The cache is keyed by everything a result depends on (data, settings, code), so sharing
    it is exact; the book build then reuses the fits and renders the experiment tests made
    instead of computing them a second time (minutes of make test). Under pytest-xdist
    (``make test``) the workers of one run share it: it lies beside their own temporary
    folders, and the result cache computes a result once when two workers need it at the
    same moment (a lock per result)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent                    # the run's folder, above each worker's own
    path = base / "smoke-results"
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture
def small():
    return make_data()


@pytest.fixture(params=[np.float32, np.float64], ids=["f32", "f64"])
def small_any_dtype(request):
    return make_data(dtype=request.param)
