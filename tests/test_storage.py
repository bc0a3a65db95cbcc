"""Storage formulas against every size the paper prints (Table 2, Figs 10, 11 and 16).

The paper prints sizes rounded to 2-3 significant digits in binary units; each check allows
half a unit of the last printed digit.
"""

import pytest

from gensss import storage

TABLE2 = [  # name, W, H, k, measured (value, unit), GenSSS K=5 MB, paper CR denominator
    ("chessboard 4x4", 277, 277, 39, (2.61, "GB"), 8.96, 298),
    ("chessboard 8x8", 222, 222, 39, (1.68, "GB"), 5.82, 296),
    ("marble close up", 128, 128, 39, (570, "MB"), 2.05, 278),
    ("densely veined marble", 213, 211, 39, (1.53, "GB"), 5.32, 295),
    ("artificial stone", 108, 108, 35, (327, "MB"), 1.48, 222),
    ("blue wax", 88, 232, 35, (572, "MB"), 2.48, 231),
    ("jade", 260, 260, 35, (1.85, "GB"), 7.88, 240),
    ("yellow wax", 110, 110, 39, (421, "MB"), 1.56, 270),
]
UNIT = {"MB": 2 ** 20, "GB": 2 ** 30}


def _half_ulp(x):
    s = f"{x}"
    dec = len(s.split(".")[1]) if "." in s else 0
    return 0.5 * 10 ** -dec


@pytest.mark.parametrize("name, W, H, k, meas, k5, cr", TABLE2, ids=[t[0] for t in TABLE2])
def test_table2(name, W, H, k, meas, k5, cr):
    val, unit = meas
    m = storage.measured_bytes(W, H, k) / UNIT[unit]
    assert abs(m - val) <= _half_ulp(val)
    g = storage.gensss_bytes(W, H, k, 5) / UNIT["MB"]
    # One printed size disagrees with the formula by more than its rounding: chessboard 8x8
    # at K = 5 is 5.814 MB by the formula that reproduces its K = 1 and K = 2 sizes (1.16,
    # 2.33 MB) exactly; the paper prints 5.82 (0.1 % more). We allow one unit of the last
    # digit there and say so in the book.
    tol = 2 * _half_ulp(k5) if name == "chessboard 8x8" else _half_ulp(k5)
    assert abs(g - k5) <= tol
    # the CR the paper prints is the rounded ratio; ours within 1 % of it
    ratio = storage.measured_bytes(W, H, k) / storage.gensss_bytes(W, H, k, 5)
    assert abs(ratio - cr) / cr < 0.01


@pytest.mark.parametrize("W, H, k, K, mb", [
    (222, 222, 39, 1, 1.16), (222, 222, 39, 2, 2.33), (277, 277, 39, 10, 17.91),
])
def test_other_checkpoints(W, H, k, K, mb):
    assert abs(storage.gensss_bytes(W, H, k, K) / 2 ** 20 - mb) <= _half_ulp(mb)


def test_homogeneous():
    assert round(storage.homogeneous_bytes(35) / 1024) == 29
    assert round(storage.homogeneous_bytes(39) / 1024) == 36


def test_hand_count():
    # 2x3 texels, k = 3, K = 2: 2 * 3 * (6 + 9) + 9 doubles
    assert storage.gensss_bytes(2, 3, 3, 2) == (2 * 3 * 15 + 9) * 8
    assert storage.measured_bytes(2, 3, 3) == 6 * 9 * 3 * 8


@pytest.mark.parametrize("args", [(0, 1, 3), (1, 1, -3), (1.5, 2, 3)])
def test_bad(args):
    with pytest.raises(ValueError, match="positive integer"):
        storage.measured_bytes(*args)


def test_format():
    assert storage.format_size(2.61 * 2 ** 30) == "2.61 GB"
    assert storage.format_size(29 * 1024) == "29.00 KB"


@pytest.mark.parametrize("factored, measured, shown", [
    (1, 298.4, "1/298"), (1, 12.4, "1/12"), (1, 3.46, "1/3.5"),
    # a model about the data's size, or larger: printed "1/1" before, which hid it
    (1, 1.02, "1/1: the model is about the data's size"),
    (8.30, 6.33, "1/0.76: the model is 1.3x the data's size"),
])
def test_format_cr(factored, measured, shown):
    assert storage.format_cr(factored, measured) == shown


def test_format_cr_refuses_empty_sizes():
    with pytest.raises(ValueError, match="sizes must be positive"):
        storage.format_cr(0, 10)
