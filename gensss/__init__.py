"""GenSSS reproduced: a genetic algorithm finds the transformation of measured subsurface
scattering profiles under which K rounds of rank-1 SVD represent them best (Kurt 2021)."""

from . import storage, transforms  # noqa: F401
from .data import ScatteringData, load_data

__version__ = "0.1.0"
__all__ = ["ScatteringData", "load_data", "storage", "transforms", "__version__"]
