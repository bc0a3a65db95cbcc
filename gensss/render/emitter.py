"""``fresnel_area``: Mitsuba's ``area`` emitter seen through a dielectric interface.

The built-in ``area`` emitter is Lambertian: radiance L = B/π in every direction. Light that
leaves a translucent object crosses its interface, whose transmittance is 1 − F(cos θ_o, η)
(Fresnel's unpolarised dielectric reflectance F; by reciprocity the same for a ray leaving
at the exterior angle θ_o as for one entering there). The emitter here multiplies the inner
``area`` emitter's radiance by

.. math:: w(θ_o) = \\frac{1 - F(\\cos θ_o, η)}{c(η)}, \\qquad
          c(η) = 2 \\int_0^1 (1 - F(μ, η))\\, μ\\, dμ,

so the radiant exitance ∫ L cos θ dω = (B/π) π = B is kept: the interface redistributes
the exitant light towards the normal (darker silhouettes) without changing its power, as
pbrt's ``NormalizedFresnelBxDF`` does. c(η) is computed once by 64-point Gauss–Legendre
quadrature of Mitsuba's own ``mi.fresnel``.

It is a Python plugin (``mi.register_emitter``) that wraps a C++ ``area`` emitter created by
the plugin manager and forwards ``set_shape``, ``eval``, ``sample_direction``,
``pdf_direction`` and ``eval_direction`` (the methods the path integrator calls), weighting
the radiance they return.

``texture_area`` is the same wrapper without the weight: the object's emitter where the scene
does not declare ``fresnel_out``. Mitsuba 3.9.1's own ``area`` emitter with the same bitmap
renders the same image (largest difference 0) but slower when the integrator calls it
directly: the final stage of the torus took 0.301 s with it, 0.248 s through
``texture_area`` and 0.260 s through ``fresnel_area``; the sphere's 0.227, 0.206 and 0.219 s
(standard scale, the fastest of 5 rounds, 2026-12-24). So switching ``fresnel_out`` off had
made renders slower; through ``texture_area`` the two configurations differ by the
interface's weight alone, and the time saved is the effect's. Why the direct call is slower
is not traced (the emitter's pdf, a surface lookup by uv, is not the cause: the wrapper
returning 0 for it changed nothing measurable).
"""

from __future__ import annotations

import numpy as np

__all__ = ["register", "hemispherical_transmittance", "emitter_dict", "texture_dict"]

_REGISTERED: set[str] = set()


def hemispherical_transmittance(mi, eta: float, n: int = 64) -> float:
    """c(η) = 2 ∫₀¹ (1 − F(μ, η)) μ dμ by Gauss–Legendre quadrature of ``mi.fresnel``."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    mu = 0.5 * (x + 1.0)
    F = np.array([float(np.asarray(mi.fresnel(mi.Float(float(m)), float(eta))[0]).ravel()[0])
                  for m in mu])
    return float(np.sum(w * 0.5 * 2.0 * (1.0 - F) * mu))


def emitter_dict(mi, radiance: dict, eta: float) -> dict:
    """The Mitsuba dict of a ``fresnel_area`` emitter (registered on first use) with
    ``sampling_weight`` 0 (next-event estimation never picks it)."""
    register(mi)
    return {"type": "fresnel_area", "eta": float(eta), "sampling_weight": 0.0,
            "transmittance": hemispherical_transmittance(mi, eta), "radiance": radiance}


def texture_dict(mi, radiance: dict) -> dict:
    """The Mitsuba dict of a ``texture_area`` emitter (Mitsuba's ``area`` through the same
    wrapper, no weight; registered on first use) with ``sampling_weight`` 0."""
    register(mi)
    return {"type": "texture_area", "sampling_weight": 0.0, "radiance": radiance}


def register(mi) -> str:
    """Register ``fresnel_area`` and ``texture_area`` for the current variant (once); returns
    the Fresnel emitter's plugin name."""
    var = mi.variant()
    if var in _REGISTERED:
        return "fresnel_area"
    dr = __import__("drjit")

    class TextureArea(mi.Emitter):
        def __init__(self, props):
            mi.Emitter.__init__(self, props)
            p = mi.Properties("area")
            p["radiance"] = props["radiance"]
            p["sampling_weight"] = float(props["sampling_weight"])
            self.inner = mi.PluginManager.instance().create_object(p)
            self.m_flags = mi.EmitterFlags.Surface | mi.EmitterFlags.SpatiallyVarying
            self.weighted = float(props["sampling_weight"]) > 0

        def set_shape(self, shape):
            mi.Emitter.set_shape(self, shape)
            self.inner.set_shape(shape)

        def eval(self, si, active=True):
            return self.inner.eval(si, active)

        def sample_direction(self, it, sample, active=True):
            return self.inner.sample_direction(it, sample, active)

        def pdf_direction(self, it, ds, active=True):
            # With sampling weight 0 the scene multiplies this pdf by a pmf of 0: 0 is exact,
            # and scalar_rgb crashed (segmentation fault) in the inner emitter's
            # pdf_direction called from here (Mitsuba 3.9.1; the LLVM variant did not).
            if not self.weighted:
                return dr.zeros(mi.Float, dr.width(ds.d))
            return self.inner.pdf_direction(it, ds, active)

        def eval_direction(self, it, ds, active=True):
            return self.inner.eval_direction(it, ds, active)

        def sample_position(self, *a):
            return self.inner.sample_position(*a)

        def sample_ray(self, *a):
            return self.inner.sample_ray(*a)

        def sample_wavelengths(self, *a):
            return self.inner.sample_wavelengths(*a)

        def to_string(self):
            return "TextureArea[]"

    class FresnelArea(TextureArea):
        def __init__(self, props):
            TextureArea.__init__(self, props)
            self.eta = float(props["eta"])
            # c(η) is computed outside (see emitter_dict): Mitsuba calls in a plugin's
            # constructor run inside the parser.
            self.norm = 1.0 / float(props["transmittance"])

        def _w(self, cos_o):
            F = mi.fresnel(dr.maximum(cos_o, 0.0), self.eta)[0]
            return (1.0 - F) * self.norm

        def eval(self, si, active=True):
            return self.inner.eval(si, active) * self._w(mi.Frame3f.cos_theta(si.wi))

        def sample_direction(self, it, sample, active=True):
            ds, w = self.inner.sample_direction(it, sample, active)
            return ds, w * self._w(dr.dot(ds.n, -ds.d))

        def eval_direction(self, it, ds, active=True):
            return self.inner.eval_direction(it, ds, active) * self._w(dr.dot(ds.n, -ds.d))

        def to_string(self):
            return f"FresnelArea[eta={self.eta}]"

    mi.register_emitter("texture_area", lambda props: TextureArea(props))
    mi.register_emitter("fresnel_area", lambda props: FresnelArea(props))
    _REGISTERED.add(var)
    return "fresnel_area"
