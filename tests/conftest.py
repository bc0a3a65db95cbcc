"""Shared fixtures: small data sets, scales and Mitsuba variants."""

from __future__ import annotations

import os

# Under pytest-xdist (make test) the workers share the cores: each one's numerical libraries
# (torch, OpenBLAS) get its share of threads, as the book builder gives the kernels it runs
# side by side, not a thread per core each. The oversubscribed threads spun: with them the
# suite took 8 min 47 s of CPU and 4 min 54 s, without them 7 min 56 s and 4 min 37 s.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // _WORKERS)))

import numpy as np  # noqa: E402 (after the thread limit, which it reads when loaded)
import pytest  # noqa: E402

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
