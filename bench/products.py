"""The transposed batched product ``aᵀ b`` of NMF's sweeps: torch against numpy's BLAS.

    .venv/bin/python bench/products.py                   # blue wax at standard: 3 x 5104 x 361
    .venv/bin/python bench/products.py --n 76729 --d 1521 --rank 8 --threads 2

Prints the median milliseconds of ``torch.bmm(b.mT, a)`` (the transpose of the product,
what the NMF computed before), ``torch.bmm(a.mT, b)``, the same with ``a.mT`` made contiguous,
and :func:`gensss.runtime.tbmm` (numpy's BLAS on views of the same memory, what
:func:`gensss.baselines.nmf.clustered_hals` uses on the CPU), and how much faster ``tbmm``
is. Target: ``tbmm`` no slower than the fastest torch form (else the route through numpy
is not worth having on this machine). Asserts nothing.
"""

from __future__ import annotations

import argparse
import platform
import re
import statistics
import time
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits

from gensss.runtime import tbmm


def median_ms(f, repeat: int) -> float:
    f()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=5104, help="rows (texels)")
    ap.add_argument("--d", type=int, default=361, help="columns (kernel offsets)")
    ap.add_argument("--rank", type=int, default=6)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    g = torch.Generator().manual_seed(0)
    a = torch.rand(3, args.n, args.rank, generator=g, dtype=torch.float64)
    b = torch.rand(3, args.n, args.d, generator=g, dtype=torch.float64)
    with threadpool_limits(args.threads):
        ms = {"torch.bmm(b.mT, a)": median_ms(lambda: torch.bmm(b.transpose(1, 2), a),
                                              args.repeat),
              "torch.bmm(a.mT, b)": median_ms(lambda: torch.bmm(a.transpose(1, 2), b),
                                              args.repeat),
              "torch.bmm(a.mT.contiguous(), b)": median_ms(
                  lambda: torch.bmm(a.transpose(1, 2).contiguous(), b), args.repeat),
              "gensss.runtime.tbmm(a, b)": median_ms(lambda: tbmm(a, b), args.repeat)}
    cpu = re.findall(r"model name\s*:\s*(.*)", Path("/proc/cpuinfo").read_text()) \
        if Path("/proc/cpuinfo").is_file() else []
    print(f"3 x {args.n} x {args.d} data, rank {args.rank}, {args.threads} thread(s), median of "
          f"{args.repeat}, on {cpu[0] if cpu else platform.machine()}:")
    for name, t in ms.items():
        print(f"  {name:34s} {t:8.2f} ms")
    best_torch = min(t for name, t in ms.items() if name.startswith("torch"))
    print(f"tbmm is {best_torch / ms['gensss.runtime.tbmm(a, b)']:.2f}x the fastest torch form "
          f"({'met' if ms['gensss.runtime.tbmm(a, b)'] <= best_torch else 'NOT met'})")


if __name__ == "__main__":
    main()
