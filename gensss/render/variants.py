"""Choosing the Mitsuba 3 variant: the JIT-compiled ``llvm_ad_rgb`` where it works, else the
slow ``scalar_rgb`` with a :class:`SlowVariantWarning` that says how to get the fast one."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import warnings

__all__ = ["SlowVariantWarning", "FAST", "FALLBACK", "ENV", "available", "choose", "use"]

FAST = "llvm_ad_rgb"
FALLBACK = "scalar_rgb"
ENV = "GENSSS_MI_VARIANT"


class SlowVariantWarning(UserWarning):
    """Mitsuba runs in the scalar (one ray at a time) variant, 10-100x slower than LLVM."""


#: libLLVM 15 aborts Dr.Jit 1.x ("Cannot select: fminimum", seen here); 19 works (seen here).
_MIN_LLVM = 16


def _find_llvm() -> str | None:
    """The newest libLLVM >= 16 in the usual Debian places, or None."""
    import glob
    import re

    best, best_v = None, 0
    for p in glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM*.so*") + glob.glob(
            "/usr/lib/aarch64-linux-gnu/libLLVM*.so*") + glob.glob(
            "/usr/lib/llvm-*/lib/libLLVM*.so*"):
        m = re.search(r"libLLVM[-.](?:so\.)?(\d+)", os.path.basename(p))
        if m and int(m.group(1)) >= _MIN_LLVM and int(m.group(1)) > best_v:
            best, best_v = p, int(m.group(1))
    return best


def _mi():
    # Dr.Jit picks the first libLLVM it finds, which can be one too old to work; point it at
    # a recent one unless the user already chose (DRJIT_LIBLLVM_PATH).
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        lib = _find_llvm()
        if lib:
            os.environ["DRJIT_LIBLLVM_PATH"] = lib
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("gensss.render needs Mitsuba 3: pip install 'gensss[render]' "
                          "(mitsuba==3.9.1)") from exc
    # Dr.Jit sizes its thread pool by the CPUs this process may use; with one (a 1-CPU
    # container, taskset -c 0) Mitsuba 3.9.1's Bitmap.write of an EXR file waits forever
    # (measured here: every variant, 30 s timeout; two workers write it at once).
    import drjit as dr

    if dr.thread_count() < 2:
        dr.set_thread_count(2)
    return mi


# A tiny volpath render: it JIT-compiles the kernels a slab render needs. Run in a child
# process because an LLVM too old for Dr.Jit's IR (e.g. libLLVM-15: "Cannot select: fminimum")
# aborts the whole process instead of raising.
_PROBE = """
import sys, mitsuba as mi
mi.set_variant(sys.argv[1])
s = mi.load_dict({"type": "scene", "integrator": {"type": "volpath", "max_depth": 4},
    "sensor": {"type": "orthographic", "film": {"type": "hdrfilm", "width": 2, "height": 2},
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0],
                                                          up=[0, 1, 0])},
    "light": {"type": "spot", "to_world": mi.ScalarTransform4f().look_at(
        origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0])},
    "box": {"type": "cube", "bsdf": {"type": "null"},
            "interior": {"type": "homogeneous", "sigma_t": 1.0, "albedo": 0.5}}})
img = mi.render(s, spp=1)
print(float(mi.TensorXf(img).numpy().sum()) >= 0)
"""


@functools.lru_cache(maxsize=None)
def _works(name: str) -> bool:
    """True if ``name`` is compiled in and renders (LLVM variants need a recent libLLVM)."""
    mi = _mi()
    if name not in mi.variants():
        return False
    if name.startswith("scalar"):
        return True
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE, name], capture_output=True,
                             text=True, timeout=300, env=dict(os.environ))
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0 and res.stdout.strip().endswith("True")


def available(name: str) -> bool:
    """Whether Mitsuba variant ``name`` is compiled in and runs on this machine."""
    return _works(name)


def choose() -> str:
    """The variant to use: ``$GENSSS_MI_VARIANT`` if set, else llvm_ad_rgb, else scalar_rgb.

    Warns with :class:`SlowVariantWarning` when falling back to the scalar variant.
    """
    env = os.environ.get(ENV, "").strip()
    if env:
        if not _works(env):
            raise ValueError(f"{ENV}={env!r} is not a usable Mitsuba variant here; compiled "
                             f"in: {', '.join(_mi().variants())}")
        return env
    if _works(FAST):
        return FAST
    warnings.warn(
        f"Mitsuba variant {FAST} is unavailable (no libLLVM, or one too old for Dr.Jit, which "
        f"aborts when compiling); using the slow "
        f"{FALLBACK}. To get the fast one: apt-get install -y libllvm19, or point "
        f"DRJIT_LIBLLVM_PATH=/path/to/libLLVM.so at an installed LLVM; set {ENV} to force a "
        f"variant.", SlowVariantWarning, stacklevel=2)
    return FALLBACK


def use(variant: str | None = None):
    """Set the Mitsuba variant (``variant`` or :func:`choose`) and return the module."""
    mi = _mi()
    name = variant or choose()
    if not _works(name):
        raise ValueError(f"variant {name!r} is not usable here; compiled in: "
                         f"{', '.join(mi.variants())}")
    mi.set_variant(name)
    return mi
