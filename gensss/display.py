"""The display transform, one for the figures and the image metrics alike: how an RGB array
is laid out, the exposure it is shown at, and its sRGB encoding.

A comparison of two images (:func:`gensss.render.compare`) measures them as they are
shown, so this module computes: it is in the result cache's key, where the plotting is
not. Colour rules: linear RGB is encoded for display with
``colour.cctf_encoding(x, "sRGB")``, never an ad-hoc gamma; colour differences are CIEDE2000
(:func:`gensss.metrics.delta_e2000`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["LAYOUTS", "hwc", "finite", "srgb", "auto_exposure"]

#: How :func:`hwc` reads a (3, H, 3) array: "first" for texel maps (albedo, E, B: the
#: package's (3, H, W), as :class:`gensss.ScatteringData` and the renderer's transport
#: give them), "last" for rendered images ((h, w, 3), as :func:`gensss.render.render`).
LAYOUTS = ("first", "last")


def hwc(image: Any, ambiguous: str = "first", name: str = "image") -> np.ndarray:
    """An RGB array as (H, W, 3). The axis of length 3 holds the channels: (3, H, W) is
    channels first, (H, W, 3) channels last; a (3, H, 3) array, where both could, is read
    as ``ambiguous`` says (:data:`LAYOUTS`): channels first for texel maps (the package's
    layout), last for rendered images. ``name`` names the input in the error."""
    if ambiguous not in LAYOUTS:
        raise ValueError(f"ambiguous must be one of {LAYOUTS}, got {ambiguous!r}")
    a = np.asarray(image)
    if a.ndim != 3 or 3 not in (a.shape[0], a.shape[-1]):
        raise ValueError(f"{name}: expected an RGB image of shape (3, H, W) or (H, W, 3), "
                         f"got {a.shape}")
    first = a.shape[0] == 3 and (a.shape[-1] != 3 or ambiguous == "first")
    return np.moveaxis(a, 0, -1) if first else a


def finite(a: Any) -> np.ndarray:
    """``a`` as float64 with NaN and inf replaced by 0: for display values (:func:`srgb`)
    and exposures only; false-colour maps of values show them (plots.images)."""
    a = np.asarray(a, dtype=np.float64)
    return np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)


def srgb(linear: Any, exposure: float = 1.0) -> np.ndarray:
    """Display values in [0, 1] for linear RGB: clip ``exposure * linear`` to [0, 1], then
    encode with the sRGB transfer function of colour-science. NaN and inf become 0."""
    import colour

    from .data import is_positive_real

    if not is_positive_real(exposure):
        raise ValueError(f"exposure must be a positive finite number, got {exposure!r}")
    x = np.clip(finite(linear) * exposure, 0.0, 1.0)
    return np.clip(np.asarray(colour.cctf_encoding(x, function="sRGB")), 0.0, 1.0)


def auto_exposure(image: Any, percentile: float = 99.5) -> float:
    """The exposure that shows the ``percentile`` of a linear image as white (1 / that
    value). Where the percentile is 0 (less than 0.5 % of the pixels lit) the image's
    maximum is used instead; 1 for an image with no positive finite value, or one so dim
    that the reciprocal overflows. NaN and inf count as 0."""
    a = finite(image)
    for v in (float(np.percentile(a, percentile)) if a.size else 0.0,
              float(a.max()) if a.size else 0.0):
        if v > 0 and np.isfinite(1.0 / v):
            return 1.0 / v
    return 1.0
