import pytest

pytest.importorskip("mitsuba")

from gensss.render import SlowVariantWarning, variants  # noqa: E402

pytestmark = pytest.mark.mitsuba


def test_env_override(monkeypatch):
    monkeypatch.setenv(variants.ENV, "scalar_rgb")
    assert variants.choose() == "scalar_rgb"


def test_env_override_rejects_unknown(monkeypatch):
    monkeypatch.setenv(variants.ENV, "no_such_variant")
    with pytest.raises(ValueError, match="GENSSS_MI_VARIANT"):
        variants.choose()


def test_fallback_warns_with_instructions(monkeypatch):
    monkeypatch.delenv(variants.ENV, raising=False)
    monkeypatch.setattr(variants, "_works", lambda name: name == variants.FALLBACK)
    with pytest.warns(SlowVariantWarning, match="libllvm19"):
        assert variants.choose() == "scalar_rgb"


def test_fast_variant_chosen_without_warning(monkeypatch):
    monkeypatch.delenv(variants.ENV, raising=False)
    monkeypatch.setattr(variants, "_works", lambda name: True)
    assert variants.choose() == variants.FAST  # warnings are errors: none may be raised


def test_slow_warning_is_a_user_warning():
    assert issubclass(SlowVariantWarning, UserWarning)
