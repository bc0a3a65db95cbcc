"""The quick generator: a spatially varying albedo under one homogeneous diffusion profile."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..data import ScatteringData, exit_inside, is_positive_real
from .dipole import JENSEN_COEFFICIENTS, profile_params
from .footprint import texel_integrals

__all__ = ["albedo_material", "smooth_noise"]


def smooth_noise(height: int, width: int, scale_px: float, rng) -> np.ndarray:
    """Band-limited noise in [0, 1]: white noise blurred by a Gaussian of ``scale_px`` texels
    (periodic boundary so the statistics do not change at the edges), then min-max scaled.

    Returns
    -------
    ndarray of shape (height, width), float64
    """
    g = np.random.default_rng(rng)
    n = ndimage.gaussian_filter(g.standard_normal((height, width)), max(scale_px, 1e-3),
                                mode="wrap")
    lo, hi = n.min(), n.max()
    return (n - lo) / (hi - lo) if hi > lo else np.full_like(n, 0.5)


def albedo_material(width: int, height: int, kernel: int, *, pitch_mm: float = 0.5,
                    rng=None, dtype=np.float64) -> ScatteringData:
    """A spatially varying albedo under a homogeneous diffusion profile.

    ``values[c, i, d] = a_c(x_i) * P_c(d) / sum_d P_c(d)``, where ``P_c`` is the Jensen dipole
    of Jensen's marble integrated over each exit texel's footprint and ``a_c`` a smooth,
    patchy albedo map in [0.25, 0.9]. Offsets whose exit texel leaves the sample are 0, so
    interior rows sum to exactly ``a_c(x_i)`` and border rows to less (never above 1).
    Each channel of the interior is exactly rank 1 (albedo outer profile): the easy case the
    first chapter starts from.

    Parameters
    ----------
    width, height : int
        Sample size in texels.
    kernel : int
        Odd kernel size k (D = k*k offsets).
    pitch_mm : float
        Texel side in mm; sets how wide the profile is in texels.
    rng : None, int or numpy.random.Generator
        Seed or generator for the albedo map (``np.random.default_rng(rng)``).
    dtype : float32 or float64
        Dtype of ``values``.

    Returns
    -------
    ScatteringData
        ``values`` of shape (3, height*width, kernel*kernel); ``meta["albedo"]`` holds the
        map of shape (3, height, width) as a nested list.

    Examples
    --------
    >>> from gensss.synth import albedo_material
    >>> data = albedo_material(8, 6, 5, rng=0)
    >>> data.shape
    (3, 48, 25)
    """
    data_k = ScatteringData(np.zeros((3, 1, int(kernel) ** 2)), width=1, height=1,
                            kernel=kernel)          # validates kernel the usual way
    k = data_k.kernel
    for nm, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
            raise ValueError(f"albedo_material: {nm} must be a positive integer, got {v!r}")
    if not is_positive_real(pitch_mm):
        raise ValueError(f"albedo_material: pitch_mm must be positive, got {pitch_mm!r}")
    g = np.random.default_rng(rng)
    # Smooth variation plus a few sharp-edged patches: heterogeneous but rank 1 per channel.
    base = np.array([0.80, 0.62, 0.45])
    amp = np.array([0.10, 0.15, 0.20])
    smooth = smooth_noise(height, width, max(width, height) / 6, g)
    a = base[:, None, None] + amp[:, None, None] * (smooth[None] - 0.5) * 2
    patches = smooth_noise(height, width, max(width, height) / 10, g) > 0.7
    a = np.where(patches[None], a * np.array([0.55, 0.8, 1.1])[:, None, None], a)
    a = np.clip(a, 0.25, 0.9)

    m = JENSEN_COEFFICIENTS["marble"]
    p = profile_params(np.asarray(m["sigma_a"]), np.asarray(m["sigma_s"]), np.asarray(1.5))
    prof = texel_integrals(p, k, pitch_mm)
    prof /= prof.sum(axis=1, keepdims=True)

    ok = exit_inside(width, height, k)
    vals = a.reshape(3, -1)[:, :, None] * prof[:, None, :] * ok[None]
    return ScatteringData(vals.astype(dtype), width=width, height=height, kernel=k,
                          pitch_mm=pitch_mm, name="albedo_material",
                          meta={"generator": "gensss.synth.albedo_material",
                                "profile": "jensen dipole, Jensen 2001 marble, eta 1.5",
                                "albedo": a.tolist() if a.size <= 4096 else None})
