"""Rendering with Mitsuba 3; the only part of gensss that imports mitsuba.

Mitsuba is imported lazily (on first use), so ``import gensss.render`` works without it.
"""

from .variants import SlowVariantWarning, available, choose, use

__all__ = ["SlowVariantWarning", "available", "choose", "use"]
