"""The transformation family searched by the GA (the paper's Table 1, reconstructed).

Table 1 of the paper did not survive. What the text says: 15 transformations, IDs 1-15, of
which IDs 1, 4 and 11 are hand-picked seeds and the others automatic variations "close by in
the search space"; IDs 1 and 2 differ in being applied per colour channel (per channel is
better); IDs 10-15 first divide R'_d by its maximum, so values lie in [0, 1], which cuts the
GA's generations (IDs 9 vs 13); IDs 14 and 15 apply the transformation only over a
GA-chosen range of d starting at d = 0 and lower the mean rank-1 RMSE by 3.835 % and
2.875 %. ID 14, used from then on, has the parameters max(R'_d), alpha_d and range, with
0 < alpha_d < inf and 0 < range < max(d); alpha_d and range are the genes (N = 2, P = 20),
the text calls it "an exponential transformation", and 9 scalars are stored in all (3 per
channel). Non-negativity comes from constraints on the genes, not from the factorization.

This module is the project's **reconstruction**: 15 transformations built from a few
operators (power, logarithm, saturating exponential, power with offset, log of a power),
varied along the axes the text names: per colour channel or shared (IDs 1 vs 2), with and
without division by the channel maximum (IDs 10-15; IDs 9 vs 13 differ only in that), and
with and without a GA-chosen range of offsets |d| <= range where it applies (IDs 14, 15).
Hand-picked seeds are IDs 1, 4 and 11, as in the paper.

ID 14 is given in both readings the text allows:

- ``"power"`` (reading A): T = R^alpha where |d| <= range, R^ = R'/max, unchanged elsewhere;
  inverse R^ = max(T, 0)^(1/alpha).
- ``"log"`` (reading B): T = ln(1 + alpha R^) where |d| <= range; inverse (e^T - 1)/alpha.

Genes of logarithmic and exponential operators are ``log10`` of the rate, so the GA searches a
scale-free interval; this is a choice of ours, not the paper's.

Clamps (where the inverse is not defined on every real number the factorization can return):

- every inverse first clips T below at T(0) = 0, so a factorized value below zero maps to 0,
  never to NaN or a negative response;
- for max-normalized transformations T is also clipped above at T(1), so a reconstruction never
  exceeds the channel maximum the transformation was normalized by;
- exponentials are evaluated on arguments clipped at ``log(finfo.max) / 2``, and every
  inverse is clipped at ``finfo.max`` (no overflow to inf).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .runtime import as_tensor

__all__ = ["Transform", "get", "ids", "table", "READINGS", "DEFAULT_READING"]

READINGS = ("power", "log")
#: The reading of ID 14 used when none is named. Chosen by measurement in the book chapter
#: "The transformation search" (see gensss.experiments).
DEFAULT_READING = "power"

_ALPHA_POW = (0.02, 3.0)     # exponent of the power operator
#: A fraction of the channel maximum: genes that move no normalized value by more are the
#: identity (:meth:`Transform.snap`).
IDENTITY_TOL = 1e-6
#: A fraction of the channel maximum: genes within it of the identity, by
#: :meth:`Transform.identity_deviation`, fit as plain SVD does, or all but (the book's
#: chapters 3 and 4 count them so).
NEAR_IDENTITY_TOL = 1e-3
_LOG10_RATE = (-3.0, 6.0)    # log10 of the rate of log / saturating-exp operators
_LOG10_OFFSET = (-8.0, 0.0)  # log10 of the offset of the offset power
_BETA = (0.1, 1.0)           # exponent inside the log-power


@dataclass(frozen=True)
class Transform:
    """One transformation of Table 1 (reconstructed).

    Attributes
    ----------
    id : int
        1..15.
    op : str
        The operator: ``pow``, ``log``, ``satexp``, ``offpow``, ``logpow``, ``sqrtlog``.
    per_channel : bool
        Genes searched per colour channel (True) or one set shared by R, G, B.
    normalized : bool
        Divide by the channel maximum first (IDs 10-15).
    ranged : bool
        Apply only where |d| <= range (IDs 14, 15); ``range`` is the last gene.
    reading : str or None
        For ID 14, ``"power"`` or ``"log"``.
    """

    id: int
    op: str
    per_channel: bool
    normalized: bool
    ranged: bool
    seed: bool = False
    reading: str | None = None

    # ---- description --------------------------------------------------------------
    @property
    def gene_names(self) -> tuple[str, ...]:
        g = {"pow": ("alpha",), "log": ("log10_alpha",), "satexp": ("log10_alpha",),
             "offpow": ("alpha", "log10_beta"), "logpow": ("log10_alpha", "beta"),
             "sqrtlog": ("log10_alpha",)}[self.op]
        return g + (("range",) if self.ranged else ())

    @property
    def n_genes(self) -> int:
        return len(self.gene_names)

    @property
    def n_stored(self) -> int:
        """Scalars stored per channel: the genes, plus the maximum when normalized."""
        return self.n_genes + int(self.normalized)

    @property
    def name(self) -> str:
        x = "R^" if self.normalized else "R'"
        core = {"pow": f"{x}^a", "log": f"ln(1 + a {x})", "satexp": f"1 - exp(-a {x})",
                "offpow": f"({x} + b)^a - b^a", "logpow": f"ln(1 + a {x}^b)",
                "sqrtlog": f"ln(1 + a sqrt({x}))"}[self.op]
        parts = [core]
        if self.ranged:
            parts.append("where |d| <= range")
        parts.append("per channel" if self.per_channel else "shared by R, G, B")
        return ", ".join(parts)

    @property
    def formula(self) -> str:
        """LaTeX of the forward transformation, for the book's Table 1."""
        x = r"\hat R" if self.normalized else "R'"
        f = {"pow": f"{x}^{{\\alpha}}", "log": rf"\ln(1+\alpha {x})",
             "satexp": rf"1-e^{{-\alpha {x}}}",
             "offpow": rf"({x}+\beta)^{{\alpha}}-\beta^{{\alpha}}",
             "logpow": rf"\ln(1+\alpha {x}^{{\beta}})",
             "sqrtlog": rf"\ln(1+\alpha\sqrt{{{x}}})"}[self.op]
        if self.ranged:  # no "|": it splits table cells
            f += rf"\ \ (\lvert d\rvert \le \mathrm{{range}};\ {x}\ \text{{elsewhere}})"
        return f

    def is_identity(self, genes: Any) -> bool:
        """True where these genes make the operator the identity: the power with exponent
        exactly 1 (:meth:`snap` sets an exponent that close to 1 to exactly 1). A ranged
        transformation is then the same inside its range as outside, so a renderer can
        treat the whole kernel as linear (:mod:`gensss.render.transport` does)."""
        g = np.asarray(genes, dtype=np.float64).reshape(-1)
        return self.op == "pow" and g.size >= 1 and float(g[0]) == 1.0

    def identity_deviation(self, genes: Any) -> float:
        """How far these genes are from the identity: for a max-normalized power, the
        largest |y^p - y| over normalized values y in [0, 1], for p = alpha (forward) and
        1/alpha (inverse), as a fraction of the channel maximum (closed form: the maximum
        is at y = p^(1/(1-p)), about 1/e); infinite for every other operator."""
        if self.op != "pow" or not self.normalized:
            return math.inf
        a = float(np.asarray(genes, dtype=np.float64).reshape(-1)[0])
        dev = 0.0
        for p in (a, 1.0 / a):
            if p != 1.0:
                y = p ** (1.0 / (1.0 - p))
                dev = max(dev, abs(y ** p - y))
        return dev

    def snap(self, genes: Any, tol: float = IDENTITY_TOL) -> np.ndarray:
        """The genes with a power exponent set to exactly 1 where they move no normalized
        value by more than ``tol`` of the channel maximum (:meth:`identity_deviation`).

        The GA's optimum often lies on a flat plateau around alpha = 1 (an exponent of
        0.9999984 on the paper-scale chessboard 4x4), which changes no value by more than
        6e-7 of the maximum but makes a renderer evaluate the transformation at every offset
        of its range instead of K convolutions. The default tolerance, 1e-6 of the maximum,
        is 8 float32 steps at the maximum."""
        g = np.array(genes, dtype=np.float64, copy=True)
        if self.identity_deviation(g) <= tol:
            g.reshape(-1)[0] = 1.0
        return g

    def bounds(self, data: Any = None, *, kernel: int | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper gene bounds. ``range`` runs from 0 to max |d| of the kernel, so
        a ScatteringData (or ``kernel=``) is needed for ranged transformations."""
        per = {"alpha": _ALPHA_POW, "log10_alpha": _LOG10_RATE, "log10_beta": _LOG10_OFFSET,
               "beta": _BETA}
        lo, hi = [], []
        for g in self.gene_names:
            if g == "range":
                k = kernel if kernel is not None else getattr(data, "kernel", None)
                if k is None:
                    raise ValueError(f"transformation {self.id} has a range gene: pass the data "
                                     "or kernel= to bounds()")
                rmax = math.hypot(k // 2, k // 2)
                lo.append(0.0)
                hi.append(max(rmax, 1e-9))
            else:
                lo.append(per[g][0])
                hi.append(per[g][1])
        return np.array(lo), np.array(hi)

    # ---- maths ------------------------------------------------------------------------
    def forward(self, x: Any, genes: Any, *, radius: Any = None, scale: Any = None,
                aligned: bool = False) -> Any:
        """Transform one channel.

        Parameters
        ----------
        x : ndarray or Tensor of shape (..., D)
            R' of one channel (non-negative).
        genes : array of shape (n_genes,) or (P, n_genes)
            With P rows the result has a leading population axis: (P, ..., D).
        radius : array of shape (D,)
            |d| in texels; needed by ranged transformations.
        scale : float
            The channel maximum; needed by normalized transformations.
        aligned : bool
            With genes of shape (P, n_genes): ``x`` already has the population axis first,
            shape (P, ..., D), and member p's genes apply to ``x[p]``.
        """
        return self._apply(x, genes, radius, scale, inverse=False, aligned=aligned)

    def inverse(self, y: Any, genes: Any, *, radius: Any = None, scale: Any = None,
                aligned: bool = False) -> Any:
        """Undo :meth:`forward`; never NaN, never negative (see the module's clamps)."""
        return self._apply(y, genes, radius, scale, inverse=True, aligned=aligned)

    def _apply(self, x: Any, genes: Any, radius: Any, scale: Any, *, inverse: bool,
               aligned: bool = False) -> Any:
        is_np = not isinstance(x, torch.Tensor)
        xt = as_tensor(x) if is_np else x
        if not xt.is_floating_point():
            xt = xt.to(torch.float64)
        g = torch.as_tensor(np.asarray(genes, dtype=np.float64) if not isinstance(
            genes, torch.Tensor) else genes, dtype=torch.float64, device=xt.device)
        if g.ndim not in (1, 2) or g.shape[-1] != self.n_genes:
            raise ValueError(f"genes of transformation {self.id} must have shape ({self.n_genes},)"
                             f" or (P, {self.n_genes}) for {self.gene_names}; got "
                             f"{tuple(g.shape)}")
        batched = g.ndim == 2
        if aligned and (not batched or xt.ndim < 2 or xt.shape[0] != g.shape[0]):
            raise ValueError(f"aligned=True needs genes (P, n_genes) and x (P, ..., D); got "
                             f"{tuple(g.shape)} and {tuple(xt.shape)}")
        if batched:
            shape = (g.shape[0],) + (1,) * (xt.ndim - 1 if aligned else xt.ndim)
            gs = [g[:, j].reshape(shape).to(xt.dtype) for j in range(self.n_genes)]
        else:
            gs = [g[j].to(xt.dtype) for j in range(self.n_genes)]
        if self.normalized:
            if scale is None:
                raise ValueError(f"transformation {self.id} divides by the channel maximum: "
                                 "pass scale=")
            s = float(scale)
            if not (math.isfinite(s) and s >= 0):
                raise ValueError(f"scale must be a finite non-negative number, got {scale!r}")
            s = s if s > 0 else 1.0  # an all-zero channel: nothing to normalize
        else:
            s = 1.0
        core = gs[:-1] if self.ranged else gs
        if inverse:
            y = _inverse_op(self.op, xt, core, clip_top=self.normalized)
            y = y * s if s != 1.0 else y
        else:
            xh = xt / s if s != 1.0 else xt
            y = _forward_op(self.op, xh, core)
        if self.ranged:
            if radius is None:
                raise ValueError(f"transformation {self.id} acts on |d| <= range: pass radius=")
            r = torch.as_tensor(np.asarray(radius) if not isinstance(radius, torch.Tensor)
                                else radius, dtype=xt.dtype, device=xt.device)
            if r.shape[-1] != xt.shape[-1]:
                raise ValueError(f"radius has {r.shape[-1]} offsets, the data {xt.shape[-1]}")
            inside = r <= gs[-1]
            if inverse:
                other = torch.clamp(xt, min=0.0)
                if self.normalized:
                    other = torch.clamp(other, max=1.0)
                other = other * s if s != 1.0 else other
            else:
                other = xt / s if s != 1.0 else xt
            y = torch.where(inside, y, other)
        elif batched and not aligned and y.ndim == xt.ndim:
            y = y.expand((g.shape[0],) + tuple(xt.shape))
        if inverse:  # a pow(1/alpha) of a huge value must not become inf
            y = torch.clamp(y, max=torch.finfo(y.dtype).max)
        return y.numpy() if is_np else y


def _rate(g: torch.Tensor) -> torch.Tensor:
    return torch.pow(10.0, g) if isinstance(g, torch.Tensor) else 10.0 ** g


def _expclip(t: torch.Tensor) -> torch.Tensor:
    """``t`` clamped where expm1(t) is still finite (just below ln of the dtype's maximum):
    the inverse of a log operator gives back every value it can represent; what the rate's
    division or a power takes past the maximum is clamped there (:meth:`Transform.apply`).
    (The limit was half that, which returned 1.8e22 for 1e30 in float32, silently.)"""
    lim = math.log(torch.finfo(t.dtype).max) * (1.0 - 1e-6)
    return torch.clamp(t, max=lim)


def _pow(x: torch.Tensor, a) -> torch.Tensor:
    """x^a for x >= 0, a > 0 as exp(a log x): 3-4x faster than torch.pow with a tensor or
    float exponent on the CPU here (measured: 14 + 12 ns vs 50 ns an element), equal to
    round-off, and exact at x = 0 (exp(-inf) = 0)."""
    return torch.exp(a * torch.log(x))


def _forward_op(op: str, x: torch.Tensor, g: list) -> torch.Tensor:
    x = torch.clamp(x, min=0.0)
    if op == "pow":
        return _pow(x, g[0])
    if op == "log":
        return torch.log1p(_rate(g[0]) * x)
    if op == "satexp":
        return -torch.expm1(-_rate(g[0]) * x)
    if op == "offpow":
        # (x + b)^a - b^a as b^a expm1(a log1p(x / b)): the difference of two powers lost
        # every digit where x / b is below the dtype's resolution (data of 1e-20, b >= 1e-8)
        b = _rate(g[1])
        return torch.pow(b, g[0]) * torch.expm1(g[0] * torch.log1p(x / b))
    if op == "logpow":
        return torch.log1p(_rate(g[0]) * torch.pow(x, g[1]))
    if op == "sqrtlog":
        return torch.log1p(_rate(g[0]) * torch.sqrt(x))
    raise ValueError(f"unknown operator {op!r}")


def _inverse_op(op: str, y: torch.Tensor, g: list, *, clip_top: bool) -> torch.Tensor:
    y = torch.clamp(y, min=0.0)  # T(0) = 0 for every operator
    if clip_top:  # never above T(1): the reconstruction stays <= the channel maximum
        one = torch.ones((), dtype=y.dtype, device=y.device)
        y = torch.minimum(y, _forward_op(op, one, g))
    if op == "pow":
        return _pow(y, 1.0 / g[0])
    if op == "log":
        return torch.expm1(_expclip(y)) / _rate(g[0])
    if op == "satexp":
        # 1 - y must stay positive: y < 1 by at least the dtype's resolution
        eps = torch.finfo(y.dtype).eps
        return -torch.log1p(-torch.clamp(y, max=1.0 - eps)) / _rate(g[0])
    if op == "offpow":  # x = b expm1(log1p(y / b^a) / a), the forward form's inverse
        b = _rate(g[1])
        ba = torch.pow(b, g[0])
        return torch.clamp(b * torch.expm1(torch.log1p(y / ba) / g[0]), min=0.0)
    if op == "logpow":
        return torch.pow(torch.expm1(_expclip(y)) / _rate(g[0]), 1.0 / g[1])
    if op == "sqrtlog":
        return torch.square(torch.expm1(_expclip(y)) / _rate(g[0]))
    raise ValueError(f"unknown operator {op!r}")


_FAMILY: dict[int, dict] = {
    1: dict(op="pow", per_channel=True, normalized=False, ranged=False, seed=True),
    2: dict(op="pow", per_channel=False, normalized=False, ranged=False),
    3: dict(op="offpow", per_channel=True, normalized=False, ranged=False),
    4: dict(op="log", per_channel=True, normalized=False, ranged=False, seed=True),
    5: dict(op="log", per_channel=False, normalized=False, ranged=False),
    6: dict(op="satexp", per_channel=True, normalized=False, ranged=False),
    7: dict(op="satexp", per_channel=False, normalized=False, ranged=False),
    8: dict(op="sqrtlog", per_channel=True, normalized=False, ranged=False),
    9: dict(op="logpow", per_channel=True, normalized=False, ranged=False),
    10: dict(op="pow", per_channel=True, normalized=True, ranged=False),
    11: dict(op="log", per_channel=True, normalized=True, ranged=False, seed=True),
    12: dict(op="satexp", per_channel=True, normalized=True, ranged=False),
    13: dict(op="logpow", per_channel=True, normalized=True, ranged=False),
    14: dict(op=None, per_channel=True, normalized=True, ranged=True),
    15: dict(op="satexp", per_channel=True, normalized=True, ranged=True),
}


def ids() -> list[int]:
    return sorted(_FAMILY)


def get(tid: int | Transform, *, reading: str | None = None) -> Transform:
    """The transformation with ID ``tid`` (1..15). ``reading`` selects ID 14's reading."""
    if isinstance(tid, Transform):
        return tid
    if isinstance(tid, bool) or not isinstance(tid, (int, np.integer)) or int(tid) not in _FAMILY:
        raise ValueError(f"unknown transformation ID {tid!r}; IDs are 1..15 (Table 1, "
                         "reconstructed)")
    tid = int(tid)
    spec = dict(_FAMILY[tid])
    if tid == 14:
        reading = DEFAULT_READING if reading is None else reading
        if reading not in READINGS:
            raise ValueError(f"unknown reading {reading!r} of transformation 14; one of "
                             f"{READINGS}")
        spec["op"] = "pow" if reading == "power" else "log"
        spec["reading"] = reading
    elif reading is not None:
        raise ValueError(f"reading= applies to transformation 14 only, not {tid}")
    return Transform(id=tid, **spec)


def table(kernel: int = 35) -> list[dict]:
    """Rows of the reconstructed Table 1 (ID 14 in both readings)."""
    rows = []
    for t in [get(i) for i in ids() if i != 14] + [get(14, reading=r) for r in READINGS]:
        lo, hi = t.bounds(kernel=kernel)
        rows.append(dict(id=t.id, reading=t.reading, name=t.name, formula=t.formula,
                         genes=t.gene_names, lower=lo.tolist(), upper=hi.tolist(),
                         per_channel=t.per_channel, normalized=t.normalized, ranged=t.ranged,
                         seed=t.seed, stored_per_channel=t.n_stored))
    rows.sort(key=lambda r: (r["id"], r["reading"] or ""))
    return rows
