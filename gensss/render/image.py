"""Rendered images: files (linear EXR, sRGB PNG) and comparisons against a reference.

- **EXR** keeps the linear HDR radiance (float32, Mitsuba's own writer).
- **PNG** is the sRGB encoding (colour-science's ``cctf_encoding``, through
  :func:`gensss.display.srgb`) of ``exposure`` × the linear image clipped to [0, 1]: a
  display copy; metrics never read it.
- **One scale for the eye and the metrics: the displayed white.** A comparison shows and
  measures its images at one exposure, the reference's :func:`gensss.display.auto_exposure`
  (its 99.5th-percentile value shows as white; ``exposure=`` overrides). The white is
  1 / exposure in linear radiance, and PSNR, CIEDE2000 and the ×10 differences are taken
  relative to it, so scaling both images by one factor changes none of them (the RMSE,
  of the linear radiance, scales with them).
- **RMSE** over all pixels and channels of the linear images; **PSNR** of the displayed
  images (sRGB-encoded values in [0, 1], peak 1: the PSNR of 8-bit images, without their
  rounding). Of the linear radiance, PSNR had needed a peak: the reference's maximum, a
  highlight's or a firefly's, lifted the PSNR of scenes with one by tens of dB, and the
  displayed white let a hot pixel's error (10⁹ times white on the globe) drive it below
  zero.
- **False-colour difference ×10** (the paper's): ``10 · mean_c |ref − test| / white``
  clipped to [0, 1], on matplotlib's ``jet`` colour map.
- **ΔE2000** per pixel via colour-science (:func:`gensss.metrics.delta_e2000`), on the
  linear images times the exposure and clipped to [0, 1]: the images as displayed.
- **The object's pixels**: every metric again over the pixels whose centre sees the
  translucent object (``mask=``, :func:`gensss.render.object_mask`), whose share of the
  frame is the framing's choice.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write, check_output_dir, publish_mode
from ..display import auto_exposure, hwc, srgb

__all__ = ["write_exr", "write_png", "write_display_png", "read_exr", "compare",
           "difference_x10", "to_srgb8", "save_map_png"]


def _hwc(image: Any, ambiguous: str = "last") -> np.ndarray:
    """An image as float64 (H, W, 3) by the package's one layout rule
    (:func:`gensss.display.hwc`): a (3, H, 3) array read channels last, as renders are, or
    as ``ambiguous`` says ("first" for texel maps)."""
    return hwc(np.asarray(image, dtype=np.float64), ambiguous)


def _exposure(ref: np.ndarray, exposure: float | None) -> float:
    """The display exposure of a comparison: the reference's :func:`auto_exposure` unless
    given; refused for an all-zero reference (it has no white) or a bad value."""
    from ..data import is_positive_real

    if exposure is not None:
        if not is_positive_real(exposure):
            raise ValueError(f"exposure must be a positive finite number, got {exposure!r}")
        return float(exposure)
    if not ref.max() > 0:
        raise ValueError("the reference image is all zero: no white to scale by (nothing of "
                         "the scene is lit and seen: check the camera, the light and the "
                         "object's size)")
    return auto_exposure(ref)


def write_exr(path: str | os.PathLike, image: Any) -> Path:
    """Write linear RGB (H, W, 3) as a float32 OpenEXR file, atomically."""
    from .variants import use

    mi = use()
    p = check_output_dir(path)
    if p.suffix.lower() != ".exr":
        raise ValueError(f"{p}: an EXR file name must end in .exr")
    tmp = p.with_name(f".{p.stem}.{os.getpid()}.part.exr")
    try:
        mi.Bitmap(np.ascontiguousarray(_hwc(image), dtype=np.float32)).write(str(tmp))
        publish_mode(tmp)
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def read_exr(path: str | os.PathLike) -> np.ndarray:
    """A linear RGB image (H, W, 3), float64, from an EXR file."""
    from .variants import use

    mi = use()
    return np.array(mi.Bitmap(str(path)), dtype=np.float64)[..., :3]


def to_srgb8(image: Any, exposure: float = 1.0) -> np.ndarray:
    """8-bit sRGB display values (H, W, 3) of a linear image (colour-science encoding)."""
    return _to8(srgb(_hwc(image), exposure))


def _to8(display: np.ndarray) -> np.ndarray:
    """Display values in [0, 1] (already encoded) as 8-bit."""
    return np.round(np.clip(display, 0.0, 1.0) * 255.0).astype(np.uint8)


def _png_bytes(rgb8: np.ndarray) -> bytes:
    import matplotlib.image as mpimg

    buf = io.BytesIO()
    mpimg.imsave(buf, rgb8, format="png")
    return buf.getvalue()


def write_png(path: str | os.PathLike, image: Any, exposure: float = 1.0) -> Path:
    """Write the sRGB display copy of a linear image as PNG, atomically."""
    return atomic_write(path, _png_bytes(to_srgb8(image, exposure)))


def write_display_png(path: str | os.PathLike, display: Any) -> Path:
    """Write display values (H, W, 3) in [0, 1] as they are, atomically: colours that are
    display colours already (a colour map's, e.g. :func:`difference_x10`), not encoded again."""
    return atomic_write(path, _png_bytes(_to8(np.asarray(display, dtype=np.float64))))


def save_map_png(path: str | os.PathLike, texture: Any, exposure: float | None = None) -> Path:
    """Write a (3, H, W) texel map (E or B) as an sRGB PNG, row 0 (v = 0) at the top.

    ``exposure`` defaults to 1 / the map's 99.5th percentile, so the map fills the range.
    """
    t = _hwc(texture, "first")  # a texel map: (3, H, 3) is three rows of three texels
    return write_png(path, t, auto_exposure(t) if exposure is None else exposure)


def difference_x10(reference: Any, test: Any, *, gain: float = 10.0,
                   peak: float | None = None) -> np.ndarray:
    """The paper's false-colour difference: RGB (H, W, 3) in [0, 1] on ``jet``.

    ``gain · mean_c |reference − test| / peak`` clipped to [0, 1]; ``peak`` defaults to the
    reference's displayed white, 1 / its :func:`gensss.display.auto_exposure`, as in
    :func:`compare`.
    """
    import matplotlib

    ref, tst = _hwc(reference), _hwc(test)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    pk = 1.0 / _exposure(ref, None) if peak is None else float(peak)
    if not pk > 0:
        raise ValueError(f"peak must be positive, got {peak!r}")
    d = np.clip(gain * np.abs(ref - tst).mean(axis=-1) / pk, 0.0, 1.0)
    return matplotlib.colormaps["jet"](d)[..., :3]


def compare(reference: Any, test: Any, *, exposure: float | None = None,
            mask: Any = None) -> dict[str, float]:
    """Image metrics of ``test`` against ``reference`` (both linear, same shape), at the
    exposure both are displayed with (module docstring).

    Parameters
    ----------
    exposure : float, optional
        The display exposure; default the reference's :func:`gensss.display.auto_exposure`,
        the one the book's figures and ``gensss render`` use.
    mask : bool array (H, W), optional
        The object's pixels (:attr:`gensss.render.RenderResult.mask`): the same metrics
        again over them alone, ``object_`` before each name. Over the whole frame they
        depend on how much of it the object fills; over the mask they do not.

    Returns
    -------
    dict
        ``rmse`` (linear), ``psnr`` (dB, of the displayed images), ``exposure``, ``white``
        (1 / exposure, the linear value shown as white), ``delta_e_mean``, ``delta_e_p95``,
        ``delta_e_max`` (CIEDE2000 of the displayed images); with ``mask`` also
        ``object_pixels`` and ``object_rmse`` … ``object_delta_e_max`` (same exposure).
    """
    from ..metrics import delta_e2000, psnr, rmse

    ref, tst = _hwc(reference), _hwc(test)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    if not (np.isfinite(ref).all() and np.isfinite(tst).all()):
        raise ValueError("images must be finite")
    ex = _exposure(ref, exposure)
    de = np.asarray(delta_e2000(np.clip(ref * ex, 0, 1), np.clip(tst * ex, 0, 1)))
    shown = srgb(ref, ex), srgb(tst, ex)

    def stats(r, t, d, s_r, s_t, pre=""):
        return {pre + "rmse": rmse(t, r), pre + "psnr": float(psnr(s_t, s_r, peak=1.0)),
                pre + "delta_e_mean": float(d.mean()),
                pre + "delta_e_p95": float(np.percentile(d, 95)),
                pre + "delta_e_max": float(d.max())}

    out = {**stats(ref, tst, de, *shown), "white": 1.0 / ex, "exposure": ex}
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != ref.shape[:2] or m.dtype != bool:
            raise ValueError(f"mask must be a bool array of the images' {ref.shape[:2]} pixels, "
                             f"got {m.dtype} {m.shape}")
        if not m.any():
            raise ValueError("mask holds no pixel: the object is not in view (no metric of "
                             "it can be taken)")
        out.update(stats(ref[m], tst[m], de[m], shown[0][m], shown[1][m], "object_"),
                   object_pixels=int(m.sum()))
    return out
