"""The three scales every experiment and chapter runs at (``GENSSS_SCALE``).

- ``smoke``: seconds; CI and the test suite.
- ``standard``: the default book build, minutes.
- ``paper``: the paper's exact resolutions and kernels (Table 2).
"""

from __future__ import annotations

import os

__all__ = ["SCALES", "current", "check"]

SCALES = ("smoke", "standard", "paper")
DEFAULT = "standard"


def check(scale: str) -> str:
    if scale not in SCALES:
        raise ValueError(f"scale {scale!r} is not one of {', '.join(SCALES)}; pass one of "
                         "them")
    return scale


def current(scale: str | None = None) -> str:
    """``scale`` if given, else ``$GENSSS_SCALE``, else ``standard``."""
    if scale is None:
        env = os.environ.get("GENSSS_SCALE", "").strip()
        if env and env not in SCALES:
            raise ValueError(f"the environment variable GENSSS_SCALE={env!r} is not one of "
                             f"{', '.join(SCALES)}; set it to one of them or unset it "
                             f"(default {DEFAULT})")
        scale = env or DEFAULT
    return check(scale)
