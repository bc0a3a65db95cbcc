"""Storage as the paper counts it: every stored scalar a double (8 bytes), sizes binary.

These formulas reproduce every size in the paper's Table 2 and Figs 10, 11, 16 (the
numbers are in :mod:`gensss.experiments.paper`; ``tests/test_storage.py`` and
``tests/experiments/test_paper.py`` check them):

- measured data: W·H · k² · 3 doubles;
- GenSSS with K terms: K · 3 · (W·H + k²) doubles plus 9 (3 transformation parameters per
  channel);
- the homogeneous model (Sect. 6): 3 · k² doubles (29 KB for k = 35, 36 KB for k = 39);
- the compression ratio CR = factored / measured, printed as 1/x (e.g. 1/298).
"""

from __future__ import annotations

__all__ = ["DOUBLE", "measured_bytes", "gensss_bytes", "homogeneous_bytes", "format_size",
           "format_cr", "mib"]

DOUBLE = 8
#: Transformation parameters GenSSS stores with transformation 14: max, alpha, range per channel.
GENSSS_PARAMS = 9


def _pos(name: str, v: int) -> int:
    if isinstance(v, bool) or int(v) != v or v <= 0:
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def measured_bytes(width: int, height: int, kernel: int, channels: int = 3) -> int:
    """Bytes of the measured R'(x_i, d): W*H*k^2*3 doubles."""
    return (_pos("width", width) * _pos("height", height) * _pos("kernel", kernel) ** 2
            * _pos("channels", channels) * DOUBLE)


def gensss_bytes(width: int, height: int, kernel: int, K: int, *, n_params: int = GENSSS_PARAMS,
                 channels: int = 3) -> int:
    """Bytes of a GenSSS model: K*3*(W*H + k^2) doubles plus the transformation parameters
    (9 doubles for transformation 14: max, alpha, range per channel)."""
    n = _pos("width", width) * _pos("height", height)
    d = _pos("kernel", kernel) ** 2
    return (_pos("K", K) * _pos("channels", channels) * (n + d) + int(n_params)) * DOUBLE


def homogeneous_bytes(kernel: int, channels: int = 3) -> int:
    """Bytes of the homogeneous conversion of Sect. 6: g(d) per channel, 3*k^2 doubles."""
    return _pos("channels", channels) * _pos("kernel", kernel) ** 2 * DOUBLE


def mib(nbytes: int) -> float:
    return nbytes / 2 ** 20


def format_size(nbytes: float) -> str:
    """Binary units as the paper prints them (KB, MB, GB meaning 2^10, 2^20, 2^30 bytes)."""
    for unit, p in (("GB", 30), ("MB", 20), ("KB", 10)):
        if nbytes >= 2 ** p:
            return f"{nbytes / 2 ** p:.2f} {unit}"
    return f"{int(nbytes)} B"


def format_cr(factored: float, measured: float) -> str:
    """The compression ratio factored / measured as the paper prints it, ``1/x`` (x to the
    unit from 10 on, else to 2 significant digits: ``1/298``, ``1/3.5``), and a model that
    is not smaller than its data said so (``1/0.76: the model is 1.3x the data's size``)."""
    if not (factored > 0 and measured > 0):
        raise ValueError(f"sizes must be positive, got factored={factored!r}, "
                         f"measured={measured!r}")
    x = measured / factored
    cr = f"1/{x:.0f}" if x >= 10 else f"1/{x:.2g}"
    if x < 1:
        cr += f": the model is {factored / measured:.2g}x the data's size"
    elif cr == "1/1":
        cr += ": the model is about the data's size"
    return cr
