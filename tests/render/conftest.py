"""Fixtures per Mitsuba variant; a variant missing (or broken) here skips its tests."""

import pytest

VARIANTS = ("scalar_rgb", "llvm_ad_rgb")


@pytest.fixture(params=VARIANTS)
def mi_variant(request):
    pytest.importorskip("mitsuba")
    from gensss.render import variants

    name = request.param
    if not variants.available(name):
        pytest.skip(f"Mitsuba variant {name} is not usable on this machine")
    return name
