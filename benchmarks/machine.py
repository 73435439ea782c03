"""This machine's memory bandwidth, so that benchmark figures from different machines compare.

``triad_bandwidth(threads)``: the STREAM triad a = b + s c (McCalpin 1995) in numba on arrays of
2^25 doubles (256 MiB each, far beyond the caches), best of a few repeats, counting 3 doubles
moved per element (STREAM's convention, no write-allocate). A benchmark then prints each figure
as a multiple of its *bandwidth floor*: the time the bytes its step must move at least take at
that bandwidth (``floor_ns``). The byte counts are stated where each benchmark uses them.

    python benchmarks/machine.py [--threads 1,2]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

N = 1 << 25


@numba.njit(parallel=True, cache=True)
def _triad(a, b, c, s):
    for i in numba.prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def triad_bandwidth(threads: int = 1, repeats: int = 5) -> float:
    """GB/s (1e9 bytes per second) of the triad on ``threads`` threads."""
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        a, b, c = np.zeros(N), np.ones(N), np.full(N, 2.0)
        _triad(a, b, c, 3.0)  # compile, touch the pages
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            _triad(a, b, c, 3.0)
            best = min(best, time.perf_counter() - t0)
        return 3 * 8 * N / best / 1e9
    finally:
        numba.set_num_threads(old)


def floor_ns(bytes_moved: float, gbs: float) -> float:
    """Nanoseconds to move ``bytes_moved`` at ``gbs`` GB/s."""
    return bytes_moved / gbs


def bandwidth_line(threads_list) -> tuple[str, dict[int, float]]:
    bw = {t: triad_bandwidth(t) for t in threads_list}
    text = "memory bandwidth (numba STREAM triad): " + ", ".join(
        f"{bw[t]:.1f} GB/s on {t} thread{'s' if t > 1 else ''}" for t in threads_list)
    return text, bw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", default="1,2")
    args = ap.parse_args()
    print(bandwidth_line([int(t) for t in args.threads.split(",")])[0])


if __name__ == "__main__":
    main()
