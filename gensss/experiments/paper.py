"""The paper's published numbers, in one place, as the paper prints them.

Every table, figure value and claim of Kurt (2021) that the book compares against lives
here and nowhere else: the experiments, the claims ledger and the tests of the synthetic
recipes read it. Values are kept exactly as printed: sizes as strings with the paper's
units (binary: 1 MB = 2^20 bytes, 1 GB = 2^30 bytes, every stored scalar a double),
compression ratios as the printed ``"1/x"``, RMSE and PSNR as the printed decimals. Use
:func:`parse_size` and :func:`cr_inverse` to compute with them.

The material names are the keys of the recipes in ``data-synth/materials/``:
``chessboard_4x4`` (Chessboard (4 x 4)), ``chessboard_8x8``, ``marble_closeup`` (Marble
(close up)), ``veined_marble`` (Densely veined marble), ``artificial_stone``, ``blue_wax``,
``jade`` and ``yellow_wax``.

The paper's image values (RMSE and PSNR of Tables 2 and Figs 10, 11, 14) are of rendered
images of the measured data and of each representation (Mitsuba, path tracing, 16 samples
per pixel, spot lighting); the book's RMSE is in data space, so they compare only in
direction and rough size.
"""

from __future__ import annotations

__all__ = ["ALL", "FIG7", "FIG8", "TABLE3_MATERIALS", "FIG13", "FIG15", "TABLE2",
           "TABLE2_PSNR_RANGE", "TABLE2_PSNR_SURVIVING", "GEOMETRY", "TABLE3",
           "TABLE3_RATIOS", "TABLE4", "TABLE4_MEAN_FASTER", "FIG10", "FIG11",
           "FIG14", "FIG16", "MEAN_CHANGE", "parse_size", "cr_inverse"]

# --------------------------------------------------------------------------- material groups

#: Table 2's materials in the paper's order.
ALL = ("chessboard_4x4", "chessboard_8x8", "marble_closeup", "veined_marble",
       "artificial_stone", "blue_wax", "jade", "yellow_wax")
#: Fig. 7's materials (Sect. 4.3; the text names them on the bar chart).
FIG7 = ("chessboard_4x4", "chessboard_8x8", "marble_closeup", "veined_marble")
#: Fig. 8's materials are lost with the figure (only its axis survives the text); these are
#: Fig. 14's, the same comparison (NMF against GenSSS at equal storage) in rendered images.
FIG8 = ("blue_wax", "chessboard_4x4", "chessboard_8x8", "yellow_wax")
#: Table 3's materials (Sect. 5).
TABLE3_MATERIALS = ("blue_wax", "chessboard_4x4", "jade", "yellow_wax")
#: Fig. 13 (SubEdit responses; the text names blue and yellow wax) and Fig. 15 (Peers et
#: al.'s responses, the two chessboards).
FIG13 = ("blue_wax", "yellow_wax")
FIG15 = ("chessboard_4x4", "chessboard_8x8")

# --------------------------------------------------------------------------- Table 2

#: Table 2, "Properties of the factored heterogeneous subsurface scattering materials"
#: (Sect. 4.3): resolution (W, H) and kernel k in texels, measured size, K, factored size
#: ("Factored size (MB)"), the compression ratio and the RMSE of rendered images (dragon
#: scene). The sizes follow from every scalar stored as a double: measured W·H·k²·3·8
#: bytes; GenSSS K·3·(W·H + k²)·8 bytes plus 9 doubles (the transformation's parameters).
TABLE2 = {
    "chessboard_4x4": {"resolution": (277, 277), "kernel": 39, "measured": "2.61 GB", "K": 5,
                       "factored": "8.96 MB", "cr": "1/298", "rmse": 0.0229},
    "chessboard_8x8": {"resolution": (222, 222), "kernel": 39, "measured": "1.68 GB", "K": 5,
                       "factored": "5.82 MB", "cr": "1/296", "rmse": 0.0421},
    "marble_closeup": {"resolution": (128, 128), "kernel": 39, "measured": "570 MB", "K": 5,
                       "factored": "2.05 MB", "cr": "1/278", "rmse": 0.0268},
    "veined_marble": {"resolution": (213, 211), "kernel": 39, "measured": "1.53 GB", "K": 5,
                      "factored": "5.32 MB", "cr": "1/295", "rmse": 0.0568},
    "artificial_stone": {"resolution": (108, 108), "kernel": 35, "measured": "327 MB",
                         "K": 5, "factored": "1.48 MB", "cr": "1/222", "rmse": 0.0340},
    "blue_wax": {"resolution": (88, 232), "kernel": 35, "measured": "572 MB", "K": 5,
                 "factored": "2.48 MB", "cr": "1/231", "rmse": 0.0192},
    "jade": {"resolution": (260, 260), "kernel": 35, "measured": "1.85 GB", "K": 5,
             "factored": "7.88 MB", "cr": "1/240", "rmse": 0.0398},
    "yellow_wax": {"resolution": (110, 110), "kernel": 39, "measured": "421 MB", "K": 5,
                   "factored": "1.56 MB", "cr": "1/270", "rmse": 0.0225},
}
#: Table 2's PSNR column: its lowest and highest values (dB). The column's order did not
#: survive the text extraction, so no value can be assigned to a material; the same holds
#: for the rendering-time column (minutes), of which only fragments survive.
TABLE2_PSNR_RANGE = ("42.99", "49.24")
#: The PSNR values of Table 2 that survive the extraction, in the order it gives them
#: (seven of eight; not the materials' order).
TABLE2_PSNR_SURVIVING = ("43.39", "48.54", "49.24", "42.99", "47.31", "47.49", "47.11")

#: The paper's geometry (W, H, k) per material, from Table 2.
GEOMETRY = {n: (*v["resolution"], v["kernel"]) for n, v in TABLE2.items()}

# --------------------------------------------------------------------------- Tables 3 and 4

#: Table 3, "Required storage spaces of various subsurface scattering representations"
#: (Sect. 5): measured, Peers et al., SubEdit and GenSSS K = 5 ("for comparable visual
#: quality", all in double precision). The paper prints the three models' columns in MB.
TABLE3 = {
    "blue_wax": {"measured": "572 MB", "nmf": "8.29 MB", "subedit": "5.61 MB",
                 "gensss": "2.48 MB"},
    "chessboard_4x4": {"measured": "2.61 GB", "nmf": "38.07 MB", "subedit": "21.08 MB",
                       "gensss": "8.96 MB"},
    "jade": {"measured": "1.85 GB", "nmf": "25.6 MB", "subedit": "18.57 MB",
             "gensss": "7.88 MB"},
    "yellow_wax": {"measured": "421 MB", "nmf": "6.1 MB", "subedit": "3.60 MB",
                   "gensss": "1.56 MB"},
}
#: Sect. 5 on Table 3: GenSSS is "(~ 2.32x) more compact than the SubEdit representation
#: and (~ 3.71x) more compact than Peers et al.'s".
TABLE3_RATIOS = {"subedit": 2.32, "nmf": 3.71}

#: Table 4, "Rendering times (in minutes) of various heterogeneous subsurface scattering
#: representations on a dragon scene under spot lighting with a Monte Carlo path tracing
#: algorithm" (Sect. 5; 16 samples per pixel, a dual Intel Xeon E5-2640 v3 at 2.6 GHz).
TABLE4 = {
    "blue_wax": {"measured": 6.76, "nmf": 10.52, "subedit": 8.19, "gensss": 8.33},
    "chessboard_4x4": {"measured": 6.94, "nmf": 8.77, "subedit": 7.72, "gensss": 7.26},
    "jade": {"measured": 6.74, "nmf": 8.43, "subedit": 7.59, "gensss": 7.31},
    "yellow_wax": {"measured": 7.05, "nmf": 13.05, "subedit": 8.97, "gensss": 9.18},
}
#: Sect. 5 on Table 4: on average GenSSS is "~ 0.1 minutes faster than the SubEdit model"
#: and "~ 2.2 min faster than Peers et al.'s model" (minutes).
TABLE4_MEAN_FASTER = {"subedit": 0.1, "nmf": 2.2}

# --------------------------------------------------------------------------- figures

#: Fig. 10 (Sect. 4.4, parameter analysis): GenSSS at K = 1, 2, 5 on four materials,
#: rendered: data size, CR, image RMSE and PSNR as printed under each image. The
#: references are the measured data (artificial stone 327 MB, chessboard 8x8 1.68 GB,
#: marble 570 MB, yellow wax 421 MB).
FIG10 = {
    "artificial_stone": {1: ("0.3 MB", "1/1108", 0.093, 39.59),
                         2: ("0.59 MB", "1/554", 0.055, 42.24),
                         5: ("1.48 MB", "1/222", 0.034, 46.46)},
    "chessboard_8x8": {1: ("1.16 MB", "1/1475", 0.168, 38.95),
                       2: ("2.33 MB", "1/738", 0.13, 42.73),
                       5: ("5.82 MB", "1/295", 0.042, 45.24)},
    "marble_closeup": {1: ("0.41 MB", "1/1392", 0.059, 44.28),
                       2: ("0.82 MB", "1/696", 0.046, 45.98),
                       5: ("2.05 MB", "1/278", 0.027, 49.67)},
    "yellow_wax": {1: ("0.31 MB", "1/1351", 0.045, 32.51),
                   2: ("0.62 MB", "1/676", 0.035, 38.15),
                   5: ("1.56 MB", "1/270", 0.023, 47.25)},
}

#: Fig. 11 (Sect. 5): SubEdit against GenSSS K = 10 "at comparable data sizes", rendered:
#: (data size, image RMSE, PSNR) as printed. Chessboard 4x4 at K = 10 is 17.91 MB, which
#: the storage formula reproduces.
FIG11 = {
    "blue_wax": {"subedit": ("5.61 MB", 0.031, 38.57), "gensss": ("4.95 MB", 0.010, 50.27)},
    "chessboard_4x4": {"subedit": ("21.08 MB", 0.158, 43.44),
                       "gensss": ("17.91 MB", 0.013, 50.48)},
    "jade": {"subedit": ("18.57 MB", 0.049, 44.40), "gensss": ("15.75 MB", 0.028, 49.67)},
    "yellow_wax": {"subedit": ("3.60 MB", 0.029, 33.81), "gensss": ("3.12 MB", 0.016, 49.43)},
}

#: Fig. 14 (Sect. 5): the NMF-based model against GenSSS K = 5 "at equal data sizes",
#: rendered: (data size, image RMSE, PSNR) as printed.
FIG14 = {
    "blue_wax": {"nmf": ("2.48 MB", 0.037, 39.43), "gensss": ("2.48 MB", 0.019, 49.19)},
    "chessboard_4x4": {"nmf": ("8.96 MB", 0.030, 45.13), "gensss": ("8.96 MB", 0.023, 47.51)},
    "chessboard_8x8": {"nmf": ("5.82 MB", 0.047, 42.82), "gensss": ("5.82 MB", 0.042, 43.41)},
    "yellow_wax": {"nmf": ("1.56 MB", 0.034, 47.67), "gensss": ("1.56 MB", 0.023, 50.96)},
}

#: Fig. 16 (Sect. 6, homogeneous conversion): the homogeneous model's data size and CR as
#: printed ("Our model, K = 1"); the text says "RMSE = 0 for all materials". Its size is
#: 3·k² doubles: 29 KB for k = 35, 36 KB for k = 39.
FIG16 = {
    "artificial_stone": ("29 KB", "1/11650"),
    "blue_wax": ("29 KB", "1/20391"),
    "chessboard_4x4": ("36 KB", "1/76653"),
    "chessboard_8x8": ("36 KB", "1/49235"),
    "jade": ("29 KB", "1/67517"),
    "yellow_wax": ("36 KB", "1/12088"),
}

# --------------------------------------------------------------------------- Sect. 4.2

#: Sect. 4.2: "On average, transformation ID: 14 and 15 decrease the RMSE by 3.835%, and
#: 2.875%, respectively" (rank-1 SVD, relative to no transformation, over all materials);
#: percent change of the RMSE.
MEAN_CHANGE = {14: -3.835, 15: -2.875}


# --------------------------------------------------------------------------- helpers

_UNITS = {"B": 0, "KB": 10, "MB": 20, "GB": 30}


def parse_size(s: str) -> float:
    """A size as the paper prints it -> bytes, in binary units: ``'2.61 GB'`` ->
    2.61 · 2^30. Raises ValueError naming ``s`` if it is not ``'<number> <unit>'``."""
    try:
        v, u = str(s).split()
        return float(v) * 2 ** _UNITS[u]
    except (ValueError, KeyError):
        raise ValueError(f"size {s!r} is not '<number> <B|KB|MB|GB>'") from None


def cr_inverse(cr: str) -> int:
    """``'1/298'`` -> 298: x in the compression ratio CR = 1/x as the paper prints it."""
    num, sep, den = str(cr).partition("/")
    if sep != "/" or num.strip() != "1" or not den.strip().isdigit():
        raise ValueError(f"compression ratio {cr!r} is not '1/<integer>'")
    return int(den)
