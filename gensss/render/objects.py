"""Objects to render and how a material sample maps onto their texture chart.

Every object is a triangle mesh with one texture chart covering [0, 1]² (u ↔ texel column
x, v ↔ texel row y, texel (x, y) centred at ((x + ½)/W, (y + ½)/H)), generated at unit size
resting on the floor z = 0, with its seams at the back (+y) or underneath, where the scenes'
cameras (at -y, above the floor) do not look:

========== ============================================ ==================================
shape      chart                                        seams
========== ============================================ ==================================
plane      the flat square sample (developable, exact)  none; the sample's own edges
sphere     u: longitude around the x axis, v: pole to   u = 0 ≡ 1: the meridian at the back
           pole (poles at -x and +x)                    (+y); the poles at the left/right
                                                        silhouette
ellipsoid  as the sphere, semi-axes ``radii``           as the sphere
torus      u: around the ring (axis z), v: around the   u: the tube's cross-section at the
           tube, major radius 1, minor ``minor``        back (+y); v: the ring touching
                                                        the floor
cylinder   u: around the x axis, v: along it (lying     u: the line touching the floor;
           on the floor; developable, exact)            the caps (plain diffuse, not
                                                        translucent) at ±x
globe      pyvista's shipped ``load_globe`` mesh and    as the sphere (rotated so)
           its UVs (540 vertices: a coarse sphere)
ply        a PLY file with texture coordinates          wherever the file has them
========== ============================================ ==================================

Grids are built in numpy with duplicated seam vertices, so no triangle wraps around the
chart (a wrap-around triangle would overlap the whole chart and break uv → surface lookups).

Mapping (``[mapping]`` of a scene): the sample has W × H texels of pitch p mm, the object's
chart gets ``chart`` texels (Wc × Hc), and the object is sized so that its chart's world
area is Wc·Hc texels of the intended world size:

- ``scale`` (default): the whole sample is stretched over the chart (Wc, Hc) = (W, H); with
  ``chart = [fu, fv]`` the object is fu × fv times larger, so a texel is fu·p × fv·p mm in
  world space (the material looks magnified: its kernel in texels does not change);
- ``tile``: the chart is ``chart`` samples large (Wc = round(fu·W), ...) at the data's
  pitch; the sample repeats, and each tile is transported on its own: no light crosses a tile
  boundary, because the data hold no response across the sample's edge;
- ``crop``: a central window of the sample (``chart`` fractions ≤ 1) at the data's pitch.
  Without ``chart`` the window is the sample less k // 2 texels on each side of every
  periodic axis. The texels outside the window receive the irradiance of the surface beyond
  the seam (the chart wrapped around), so light crosses the seam: a closed object shows no
  dark band of lost light along its seams, only the material's own discontinuity there.
  Along a non-periodic axis the outside texels receive nothing (a cut edge). ``wrap``
  (e.g. ``["u"]``) limits the margins to some of the periodic axes: a seam the camera never
  sees (a torus's ring on the floor) then keeps the whole sample along its axis, at the price
  of a darker band along the unseen seam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ObjectMesh", "Layout", "layout", "make_object", "chart_area"]


@dataclass
class ObjectMesh:
    """A unit-size mesh with one texture chart, resting on the floor.

    Attributes
    ----------
    P : ndarray of shape (n, 3)
        Vertex positions (object units).
    F : ndarray of shape (m, 3)
        Triangles, counter-clockwise seen from outside.
    N : ndarray of shape (n, 3)
        Unit outward vertex normals.
    UV : ndarray of shape (n, 2)
        Texture coordinates in [0, 1]².
    periodic : tuple of bool
        Whether the chart wraps around along u and along v.
    seams : str
        Where the seams are.
    extras : list of dict
        Plain (non-translucent) parts, e.g. a cylinder's caps: ``{"P", "F", "N"}``.
    """

    P: np.ndarray
    F: np.ndarray
    N: np.ndarray
    UV: np.ndarray
    periodic: tuple[bool, bool]
    seams: str
    extras: list[dict] = field(default_factory=list)


def _grid(nu: int, nv: int, fn) -> tuple[np.ndarray, ...]:
    u = np.linspace(0.0, 1.0, nu + 1)
    v = np.linspace(0.0, 1.0, nv + 1)
    U, V = np.meshgrid(u, v, indexing="xy")
    P, N = fn(U, V)
    idx = np.arange((nv + 1) * (nu + 1)).reshape(nv + 1, nu + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    F = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                        np.stack([a, d, c], -1).reshape(-1, 3)])
    UV = np.stack([U, V], -1).reshape(-1, 2)
    return P.reshape(-1, 3), F, N.reshape(-1, 3), UV


def _orient(P, F, N):
    """Flip the triangles whose winding disagrees with the normals.

    Triangles of zero world area (a sphere's pole row) are kept: they still cover their part
    of the uv chart, so every texel centre finds a surface point (with zero area)."""
    e1 = P[F[:, 1]] - P[F[:, 0]]
    e2 = P[F[:, 2]] - P[F[:, 0]]
    g = np.cross(e1, e2)
    n_avg = N[F].sum(axis=1)
    flip = np.einsum("ij,ij->i", g, n_avg) < 0
    F = F.copy()
    F[flip] = F[flip][:, [0, 2, 1]]
    return F


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-30)


def _ellipsoid(radii, nu, nv):
    a, b, c = radii

    # The chart stops half a grid row short of each pole: a grid row ending in a single
    # pole vertex would have triangles of zero world area covering part of the chart
    # (texels there would get area 0). The two holes left (radius ~ π/(2 nv)) sit on the
    # silhouette, seen edge-on.
    eps = 0.5 * np.pi / nv

    def fn(U, V):
        th, ph = eps + V * (np.pi - 2 * eps), U * 2 * np.pi
        # u = 0 points to +y (the back); v runs from the pole at -x to the one at +x.
        P = np.stack([-a * np.cos(th), b * np.sin(th) * np.cos(ph),
                      c * np.sin(th) * np.sin(ph)], -1)
        N = _unit(P / np.array([a * a, b * b, c * c]))
        return P, N
    return _grid(nu, nv, fn)


def _torus(minor, nu, nv):
    def fn(U, V):
        ph = np.pi / 2 + 2 * np.pi * U          # u = 0 at the back (+y)
        ps = -np.pi / 2 + 2 * np.pi * V         # v = 0 on the ring touching the floor
        ring = 1.0 + minor * np.cos(ps)
        P = np.stack([ring * np.cos(ph), ring * np.sin(ph), minor * np.sin(ps)], -1)
        N = np.stack([np.cos(ps) * np.cos(ph), np.cos(ps) * np.sin(ph), np.sin(ps)], -1)
        return P, N
    return _grid(nu, nv, fn)


def _cylinder(length, nu, nv):
    def fn(U, V):
        ph = 2 * np.pi * U                       # u = 0 on the line touching the floor
        N = np.stack([np.zeros_like(ph), np.sin(ph), -np.cos(ph)], -1)
        P = N + np.stack([length * (V - 0.5), np.zeros_like(V), np.zeros_like(V)], -1)
        return P, N
    return _grid(nu, nv, fn)


def _disc(center, normal, n=64):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.zeros_like(t), np.cos(t), np.sin(t)], -1) + center
    P = np.vstack([center, ring])
    F = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], -1)
    N = np.tile(normal, (n + 1, 1)).astype(float)
    return {"P": P, "F": _orient(P, F, N), "N": N}


def _globe():
    import warnings

    with warnings.catch_warnings():
        # pyvista imports pooch, which imports tqdm.auto: in a Jupyter kernel without
        # ipywidgets that printed tqdm's "IProgress not found" into the book's page. Neither
        # pooch's downloads nor its bars are used: the globe ships in the wheel.
        warnings.filterwarnings("ignore", message="IProgress not found")
        import pyvista as pv
        from pyvista import examples

    m = examples.load_globe().triangulate()
    P = np.asarray(m.points, dtype=np.float64)
    UV = np.asarray(m.active_texture_coordinates, dtype=np.float64)
    F = np.asarray(m.faces).reshape(-1, 4)[:, 1:]
    # The shipped globe has its poles on z (v = 0 at -z) and u = 0 at -x; turn it so the
    # poles lie on x (v = 0 at -x) and u = 0 faces the back (+y), like our sphere.
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    P = P @ R.T
    P /= np.abs(P).max()
    del pv
    return P, F, _unit(P), UV


def _ply(path):
    from .variants import use

    mi = use()
    shape = mi.load_dict({"type": "ply", "filename": str(path)})
    p = mi.traverse(shape)
    keys = set(p.keys())
    if "vertex_texcoords" not in keys or len(np.asarray(p["vertex_texcoords"])) == 0:
        raise ValueError(f"{path}: the mesh has no texture coordinates; the translucent "
                         f"object needs a uv chart (e.g. from xatlas)")
    P = np.asarray(p["vertex_positions"], dtype=np.float64).reshape(-1, 3)
    F = np.asarray(p["faces"]).reshape(-1, 3).astype(np.int64)
    UV = np.asarray(p["vertex_texcoords"], dtype=np.float64).reshape(-1, 2)
    if "vertex_normals" in keys and len(np.asarray(p["vertex_normals"])):
        N = np.asarray(p["vertex_normals"], dtype=np.float64).reshape(-1, 3)
    else:
        N = np.zeros_like(P)
        fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
        for j in range(3):
            np.add.at(N, F[:, j], fn)
        N = _unit(N)
    c = 0.5 * (P.min(0) + P.max(0))
    P = (P - c) / np.abs(P - c).max()
    return P, F, N, UV


def make_object(obj: dict, chart: tuple[int, int] = (1, 1)) -> ObjectMesh:
    """Build the scene's ``[object]`` at unit size, on the floor, rotated and placed.

    Parameters
    ----------
    obj : dict
        The validated ``[object]`` section of a scene.
    chart : (int, int)
        The chart's size in texels (Wc, Hc); sets the aspect of the plane and the default
        length of the cylinder (2π·Hc/Wc: isometric texels).

    Returns
    -------
    ObjectMesh
    """
    shape = obj["shape"]
    Wc, Hc = chart
    extras = []
    if shape in ("sphere", "ellipsoid"):
        nu, nv = obj.get("tessellation", [192, 96])
        radii = obj.get("radii", [1.0, 1.0, 1.0]) if shape == "ellipsoid" else [1.0] * 3
        P, F, N, UV = _ellipsoid(radii, nu, nv)
        per = (True, False)
        seams = ("u = 0 ≡ 1 along the meridian at the back (+y); the poles at the left and "
                 "right silhouette (±x)")
    elif shape == "torus":
        nu, nv = obj.get("tessellation", [192, 96])
        P, F, N, UV = _torus(obj.get("minor", 0.4), nu, nv)
        per = (True, True)
        seams = ("u: the tube's cross-section at the back (+y); v: the ring on which the torus "
                 "touches the floor")
    elif shape == "cylinder":
        nu, nv = obj.get("tessellation", [192, 48])
        length = obj.get("length", 2 * np.pi * Hc / Wc)
        P, F, N, UV = _cylinder(length, nu, nv)
        per = (True, False)
        seams = ("u: the line along which the cylinder touches the floor; v's ends at the caps "
                 "(±x), which are plain diffuse discs, not translucent")
        for s in (-1, 1):
            extras.append(_disc(np.array([s * length / 2, 0.0, 0.0]), np.array([s, 0.0, 0.0])))
    elif shape == "plane":
        a = Wc / max(Wc, Hc)
        b = Hc / max(Wc, Hc)
        P, F, N, UV = _grid(8, 8, lambda U, V: (
            np.stack([a * (2 * U - 1), b * (2 * V - 1), np.full_like(U, 1e-3)], -1),
            np.stack([np.zeros_like(U), np.zeros_like(U), np.ones_like(U)], -1)))
        per = (False, False)
        seams = "none: the chart is the flat sample; its edges are the sample's edges"
    elif shape == "globe":
        P, F, N, UV = _globe()
        per = (True, False)
        seams = ("as the sphere: u = 0 ≡ 1 at the back (+y), the poles at ±x (pyvista's "
                 "globe, rotated)")
    elif shape == "ply":
        P, F, N, UV = _ply(obj["file"])
        per = (False, False)
        seams = "the file's chart boundaries"
    else:  # pragma: no cover - the scene parser rejects it
        raise ValueError(f"unknown shape {shape!r}")
    F = _orient(P, F, N)
    # Rest on the floor (plane: just above it), rotate about z, then place.
    zmin = P[:, 2].min() if shape != "plane" else 0.0
    allP = [P] + [e["P"] for e in extras]
    shift = np.array([0.0, 0.0, -zmin])
    t = math.radians(obj.get("rotate_z", 0.0))
    Rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    pos = np.asarray(obj.get("position", [0, 0, 0]), float)
    out = [(q + shift) @ Rz.T + pos for q in allP]
    N = N @ Rz.T
    for e, q in zip(extras, out[1:], strict=True):
        e["P"] = q
        e["N"] = e["N"] @ Rz.T
    return ObjectMesh(P=out[0], F=F, N=N, UV=UV, periodic=per, seams=seams, extras=extras)


def chart_area(m: ObjectMesh) -> float:
    """World area of the textured part (object units²)."""
    e1 = m.P[m.F[:, 1]] - m.P[m.F[:, 0]]
    e2 = m.P[m.F[:, 2]] - m.P[m.F[:, 0]]
    return float(0.5 * np.linalg.norm(np.cross(e1, e2), axis=1).sum())


@dataclass
class Layout:
    """How the sample's texel grid maps onto the object's chart.

    Attributes
    ----------
    mode : str
        ``scale``, ``tile`` or ``crop``.
    sample : (int, int)
        The data's (W, H).
    chart : (int, int)
        The chart's texture grid (Wc, Hc).
    kernel : int
    pitch_mm : float
        The data's texel pitch.
    texel_mm : (float, float)
        Intended world size of one chart texel along u and v (mm).
    offset : (int, int)
        Crop window origin (x, y) in the sample.
    periodic : (bool, bool)
    mm_per_unit : float
        Millimetres per object unit (set once the object is known).
    """

    mode: str
    sample: tuple[int, int]
    chart: tuple[int, int]
    kernel: int
    pitch_mm: float
    texel_mm: tuple[float, float]
    offset: tuple[int, int] = (0, 0)
    periodic: tuple[bool, bool] = (False, False)
    mm_per_unit: float = 1.0

    def to_sample(self, E: np.ndarray, area: np.ndarray):
        """Split a chart-grid irradiance into the sample-grid problems to transport.

        Parameters
        ----------
        E : ndarray of shape (3, Hc, Wc)
        area : ndarray of shape (Hc, Wc)

        Returns
        -------
        list of (E_s (3, H, W), area_s (H, W), put)
            ``put(B_s, B_chart)`` writes the part of a sample-grid exitance that belongs to
            the chart into ``B_chart`` (3, Hc, Wc).
        """
        W, H = self.sample
        Wc, Hc = self.chart
        amean = float(area[area > 0].mean()) if (area > 0).any() else 1.0
        if self.mode == "scale":
            def put(Bs, Bc):
                Bc[...] = Bs
            return [(E, np.where(area > 0, area, amean), put)]
        if self.mode == "tile":
            out = []
            for ty in range(0, Hc, H):
                for tx in range(0, Wc, W):
                    h, w = min(H, Hc - ty), min(W, Wc - tx)
                    Es = np.zeros((3, H, W))
                    As = np.full((H, W), amean)
                    Es[:, :h, :w] = E[:, ty:ty + h, tx:tx + w]
                    As[:h, :w] = np.where(area[ty:ty + h, tx:tx + w] > 0,
                                          area[ty:ty + h, tx:tx + w], amean)

                    def put(Bs, Bc, ty=ty, tx=tx, h=h, w=w):
                        Bc[:, ty:ty + h, tx:tx + w] = Bs[:, :h, :w]
                    out.append((Es, As, put))
            return out
        ox, oy = self.offset
        xs = np.arange(W) - ox
        ys = np.arange(H) - oy
        okx = (xs >= 0) & (xs < Wc)
        oky = (ys >= 0) & (ys < Hc)
        if self.periodic[0]:
            xs, okx = xs % Wc, np.ones(W, bool)
        if self.periodic[1]:
            ys, oky = ys % Hc, np.ones(H, bool)
        xi = np.clip(xs, 0, Wc - 1)
        yi = np.clip(ys, 0, Hc - 1)
        Es = E[:, yi][:, :, xi] * (oky[:, None] & okx[None, :])
        As = area[yi][:, xi]
        As = np.where(As > 0, As, amean)

        def put(Bs, Bc):
            Bc[...] = Bs[:, oy:oy + Hc, ox:ox + Wc]
        return [(Es, As, put)]


def layout(mapping: dict, width: int, height: int, kernel: int, pitch_mm: float,
           periodic: tuple[bool, bool]) -> Layout:
    """The chart grid and texel size for a sample of ``width`` × ``height`` texels.

    Parameters
    ----------
    mapping : dict
        The scene's validated ``[mapping]``.
    width, height, kernel : int
        The data's geometry.
    pitch_mm : float
        The data's texel pitch.
    periodic : (bool, bool)
        Whether the object's chart wraps along u, v.

    Returns
    -------
    Layout
    """
    mode = mapping.get("mode", "scale")
    frac = mapping.get("chart")
    if mode == "crop" and "wrap" in mapping:
        periodic = (periodic[0] and "u" in mapping["wrap"],
                    periodic[1] and "v" in mapping["wrap"])
    W, H, r = int(width), int(height), int(kernel) // 2
    if mode == "scale":
        fu, fv = frac or (1.0, 1.0)
        return Layout(mode, (W, H), (W, H), kernel, pitch_mm, (pitch_mm * fu, pitch_mm * fv),
                      periodic=periodic)
    if mode == "tile":
        fu, fv = frac
        Wc, Hc = max(1, round(fu * W)), max(1, round(fv * H))
        return Layout(mode, (W, H), (Wc, Hc), kernel, pitch_mm, (pitch_mm, pitch_mm),
                      periodic=periodic)
    if mode != "crop":
        raise ValueError(f"unknown mapping mode {mode!r}")
    if frac is None:
        Wc = W - 2 * r if periodic[0] else W
        Hc = H - 2 * r if periodic[1] else H
    else:
        Wc, Hc = max(1, round(frac[0] * W)), max(1, round(frac[1] * H))
    if Wc < 1 or Hc < 1 or Wc > W or Hc > H:
        raise ValueError(f"a crop of {Wc} x {Hc} texels does not fit a {W} x {H} sample "
                         f"(kernel {kernel}); use mapping 'scale' or 'tile'")
    return Layout(mode, (W, H), (Wc, Hc), kernel, pitch_mm, (pitch_mm, pitch_mm),
                  offset=((W - Wc) // 2, (H - Hc) // 2), periodic=periodic)
