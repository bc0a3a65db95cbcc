"""Error and size measures: RMSE, relative RMSE, PSNR, compression ratio, colour difference.

RMSE is over all 3*N*D entries unless a figure says otherwise (``per_channel=True``).
Large arrays are reduced in row blocks with float64 accumulation, so float32 data of
hundreds of millions of entries keep every digit of the sum.

RMSEs hold at every scale of float64: where the largest |difference| leaves [2^-400, 2^400]
(squares beyond ~1e154 overflow, below ~1e-154 they lose digits or vanish), the squares are
summed on the values divided by a power of two and the root multiplied back. A power of two
divides exactly, so every other RMSE is bit for bit the plain sum's. :func:`sse` itself is
the plain sum (a true sum of squares beyond 1.8e308 is not a float).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["rmse", "relative_rmse", "psnr", "compression_ratio", "sse", "model_rmse",
           "delta_e2000", "pareto_front"]


def _pair(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} vs {b.shape}")
    return a, b


def sse(a: Any, b: Any, axis: Any = None) -> np.ndarray:
    """Sum of squared differences in float64."""
    a, b = _pair(a, b)
    return np.sum((a.astype(np.float64) - b.astype(np.float64)) ** 2, axis=axis)


_SAFE = 400  # |values| in [2^-400, 2^400] square and sum without leaving float64's range


def _scaled_sse(d: np.ndarray, axis: Any = None) -> tuple[Any, int]:
    """``(s, e)`` with ``sum(d**2, axis) = s * 4**e`` (float64); ``e = 0`` unless the largest
    |d| leaves [2^-400, 2^400], when ``d`` is first divided by 2**e (exact)."""
    d = np.asarray(d, dtype=np.float64)
    m = float(np.max(np.abs(d))) if d.size else 0.0
    e = 0
    if 0 < m < math.inf and not 2.0 ** -_SAFE <= m <= 2.0 ** _SAFE:
        e = math.frexp(m)[1]
        d = np.ldexp(d, -e)
    return np.sum(d ** 2, axis=axis), e


def rmse(a: Any, b: Any, *, per_channel: bool = False) -> Any:
    """Root-mean-square error; with ``per_channel`` one value per entry of axis 0."""
    a, b = _pair(a, b)
    d = a.astype(np.float64) - b.astype(np.float64)
    if per_channel:
        if not a.size:  # no entries: 0 per channel, as the total is 0 (not 0/0)
            return np.zeros(a.shape[0] if a.ndim else 0)
        # each channel on its own scale: one scale from the largest channel gave a channel
        # 1e-170 times smaller an RMSE of exactly 0
        return np.array([math.ldexp(float(np.sqrt(s / (a.size / a.shape[0]))), e)
                         for s, e in map(_scaled_sse, d)])
    if not a.size:
        return 0.0
    s, e = _scaled_sse(d)
    return math.ldexp(float(np.sqrt(s / a.size)), e)


def relative_rmse(a: Any, reference: Any) -> float:
    """RMSE divided by the RMS of ``reference`` (scale-free)."""
    ref = np.asarray(reference, dtype=np.float64)
    rms = rmse(ref, np.zeros_like(ref)) if ref.size else 0.0
    e = rmse(a, reference)
    return e / rms if rms > 0 else e


def psnr(a: Any, reference: Any, *, peak: float | None = None) -> float:
    """Peak signal-to-noise ratio in dB; ``peak`` defaults to the reference's maximum."""
    ref = np.asarray(reference)
    p = float(np.max(ref)) if peak is None else float(peak)
    e = rmse(a, ref)
    if e == 0:
        return float("inf")
    if not p > 0:
        what = f"peak={peak!r}" if peak is not None else (
            "the reference is all zero" if p == 0 else f"the reference's maximum is {p:.3g}")
        raise ValueError(f"psnr needs a positive peak; {what}")
    return 20.0 * np.log10(p / e)


def _same_sample(model: Any, data: Any, who: str) -> None:
    """Refuse a representation and data of different samples (width, height, kernel): a
    transposed sample has the same N and D and gave a number without a word. A model that
    declares no sample (any object with ``reconstruct``) is checked by its blocks' shape."""
    if hasattr(data, "reconstruct") and hasattr(model, "values") and not hasattr(
            model, "reconstruct"):
        raise TypeError(f"{who}(model, data): the arguments are swapped; got the data "
                        f"({type(model).__name__}) first and a {type(data).__name__} second")
    try:
        d = (int(data.width), int(data.height), int(data.kernel))
    except (AttributeError, TypeError, ValueError):
        raise TypeError(f"{who}: data must be a ScatteringData; got "
                        f"{type(data).__name__}") from None
    if not any(hasattr(model, a) for a in ("width", "height", "kernel")):
        return
    try:
        m = (int(model.width), int(model.height), int(model.kernel))
    except (AttributeError, TypeError, ValueError):
        raise TypeError(f"{who}: model must give width, height and kernel as integers (a "
                        f"GenSSSModel, a baseline) or none of them; got "
                        f"{type(model).__name__}") from None
    if m != d:
        raise ValueError(f"{who}: the model is of a {m[0]} x {m[1]} sample (k = {m[2]}), the "
                         f"data {d[0]} x {d[1]} (k = {d[2]}): compare a model with the data it "
                         "was fitted to")


def compression_ratio(model: Any, data: Any) -> float:
    """Factored size / measured size (the paper's CR, e.g. 1/298), sizes as the paper counts
    them: every stored scalar a double."""
    from .storage import measured_bytes

    _same_sample(model, data, "compression_ratio")
    meas = measured_bytes(data.width, data.height, data.kernel)
    return model.storage_bytes() / meas


def model_rmse(model: Any, data: Any, *, per_channel: bool = False, block: int = 4096
               ) -> Any:
    """RMSE of a representation against the data, over all rows, reconstructed in blocks of
    ``block`` rows."""
    from .data import is_int

    if not is_int(block) or block < 1:
        raise ValueError(f"model_rmse: block must be a positive integer (rows per block), got "
                         f"{block!r}")  # (a negative one returned 0.0, 0 a bare range error)
    _same_sample(model, data, "model_rmse")
    N = data.n_texels
    # each channel's sum of squares is acc[c] * 4**scale[c]: a channel far below the others
    # keeps its digits (one scale for all three gave it an RMSE of exactly 0)
    acc, scale = np.zeros(3), [None] * 3
    for s in range(0, N, block):
        rows = np.arange(s, min(N, s + block))
        rec = np.asarray(model.reconstruct(rows))
        ref = np.asarray(data.values[:, rows])
        if rec.shape != ref.shape:
            raise ValueError(f"model_rmse: the model's reconstruct(rows) gave shape {rec.shape} "
                             f"for {len(rows)} rows; the data need {ref.shape} (3, rows, "
                             "offsets): a model of another sample?")
        diff = rec.astype(np.float64) - ref.astype(np.float64)
        for c in range(3):
            part, e = _scaled_sse(diff[c])
            if not part:
                continue  # an exact block adds nothing (and must not set the scale)
            if scale[c] is None or e > scale[c]:  # rescale what came before (exact or tiny)
                acc[c] = acc[c] if scale[c] is None else math.ldexp(acc[c], 2 * (scale[c] - e))
                scale[c] = e
            acc[c] += math.ldexp(part, 2 * (e - scale[c]))
    sc = np.array([e or 0 for e in scale])
    if per_channel:
        return np.ldexp(np.sqrt(acc / (N * data.n_offsets)), sc)
    top = int(sc.max())
    return math.ldexp(float(np.sqrt(np.ldexp(acc, 2 * (sc - top)).sum()
                                    / (3 * N * data.n_offsets))), top)


def delta_e2000(rgb_a: Any, rgb_b: Any) -> np.ndarray:
    """CIEDE2000 between two linear-sRGB images (..., 3), via colour-science."""
    import colour

    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(np.clip(np.asarray(x, float), 0, None),
                                                apply_cctf_decoding=False))
           for x in (rgb_a, rgb_b)]
    return colour.delta_E(lab[0], lab[1], method="CIE 2000")


def pareto_front(points, x: str = "bytes", y: str = "rmse") -> list:
    """The points (mappings) that no other point beats: none has both ``x`` <= and ``y`` <,
    nor ``x`` < and ``y`` <= (ties keep the first); sorted by ``x``. Points with a
    non-finite ``x`` or ``y`` are left out."""
    front, best = [], np.inf
    ok = [p for p in points if np.isfinite(p[x]) and np.isfinite(p[y])]
    for p in sorted(ok, key=lambda p: (p[x], p[y])):
        if p[y] < best:
            front.append(p)
            best = p[y]
    return front
