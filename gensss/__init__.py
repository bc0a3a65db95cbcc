"""GenSSS reproduced: a genetic algorithm finds the transformation of measured subsurface
scattering profiles under which K rounds of rank-1 SVD represent them best (Kurt 2021)."""

from . import factor, ga, metrics, storage, transforms  # noqa: F401
from .data import ScatteringData, load_data
from .fit import fit
from .model import GenSSSModel, load_model

__version__ = "0.1.0"
__all__ = ["ScatteringData", "load_data", "fit", "GenSSSModel", "load_model", "factor", "ga",
           "metrics", "storage", "transforms", "__version__"]
