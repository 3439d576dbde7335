#!/usr/bin/env python3
"""Python peers of `cargo bench -p elites-common --bench signature_dtw`.

Times, on identically distributed inputs (the same shapes and distributions; numpy's
default_rng draws, not the Rust bench's ChaCha draws):
- iisignature 0.24 `sig(path, 3)` on a 200 x 4 and a 1000 x 23 path (cumsum of N(0, 0.5^2)
  steps);
- PyPI fastdtw 0.3.4 `fastdtw(x, y, radius, dist=2)` with radius 1 and 10 on two 500 x 4
  random walks (cumsum of N(0, 1)), and reports whether the package's C extension
  (`fastdtw._fastdtw`) or its pure-Python module ran;
- an exact DTW baseline in numpy (`dtw_numpy`: the L2 cost matrix at once, then the
  recursion row by row with a cumulative minimum trick is not exact, so a plain
  anti-diagonal-free row loop over numpy rows) on the same pair.

Prints `RESULT <kernel> case=<case> seconds_per_call=<median> calls=<n>` lines like the
Rust bench, and one `INFO` line naming the fastdtw implementation.
"""

import argparse
import time

import numpy as np


def timed(f, rounds, budget):
    f()
    start = time.perf_counter()
    f()
    once = max(time.perf_counter() - start, 1e-9)
    calls = max(1, min(1_000_000, int(budget / once)))
    per_call = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            f()
        per_call.append((time.perf_counter() - start) / calls)
    per_call.sort()
    return per_call[len(per_call) // 2], calls * rounds


def report(kernel, case, result, extra=""):
    seconds, calls = result
    print(f"RESULT {kernel} case={case} seconds_per_call={seconds:.6e} calls={calls}{extra}", flush=True)


def dtw_numpy(x, y):
    """Exact DTW, L2 point cost: cost matrix in numpy, recursion over rows.

    Row i needs D[i][j] = c[i][j] + min(D[i-1][j-1], D[i-1][j], D[i][j-1]); the part
    without the left neighbour is vectorised, the left-to-right dependency is a Python loop
    over a list (the fastest plain-Python form of it).
    """
    cost = np.sqrt(((x[:, None, :] - y[None, :, :]) ** 2).sum(-1))
    m = y.shape[0]
    prev = np.full(m + 1, np.inf)
    prev[0] = 0.0
    for i in range(x.shape[0]):
        up_diag = np.minimum(prev[:-1], prev[1:]).tolist()
        row = cost[i].tolist()
        cur = [np.inf] * (m + 1)
        left = np.inf
        for j in range(m):
            v = row[j] + (up_diag[j] if up_diag[j] < left else left)
            cur[j + 1] = v
            left = v
        prev = np.array(cur)
    return float(prev[m])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--budget", type=float, default=0.5, help="seconds per round")
    args = parser.parse_args()
    import iisignature
    import fastdtw

    impl = "C extension fastdtw._fastdtw" if fastdtw.fastdtw.__module__ == "fastdtw._fastdtw" else (
        f"pure Python {fastdtw.fastdtw.__module__}")
    print(f"INFO fastdtw implementation: {impl}; iisignature {iisignature.version()}; numpy {np.__version__}")
    rng = np.random.default_rng(0)
    for points, dim in [(200, 4), (1000, 23)]:
        path = np.cumsum(0.5 * rng.standard_normal((points, dim)), axis=0)
        report("signature", f"{points}x{dim}_depth3", timed(lambda: iisignature.sig(path, 3), args.rounds, args.budget),
               f" len={iisignature.siglength(dim, 3)}")
    x = np.cumsum(rng.standard_normal((500, 4)), axis=0)
    y = np.cumsum(rng.standard_normal((500, 4)), axis=0)
    exact = dtw_numpy(x, y)
    report("dtw_l2_numpy", "500x4", timed(lambda: dtw_numpy(x, y), args.rounds, args.budget), f" value={exact:.6f}")
    for radius in (1, 10):
        value = fastdtw.fastdtw(x, y, radius=radius, dist=2)[0]
        report(f"fastdtw_l2_r{radius}", "500x4",
               timed(lambda: fastdtw.fastdtw(x, y, radius=radius, dist=2), max(1, args.rounds // 2), args.budget),
               f" value={value:.6f}")


if __name__ == "__main__":
    main()
