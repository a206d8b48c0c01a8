#!/usr/bin/env python3
"""Baseline for bench_nordland.sh: the published Delta Descriptors pipeline
re-implemented with numpy only (np.convolve "same" per dimension with zero
padding and the zero-sum fallback, then a dense cosine distance matrix and an
argmin over references), timed end to end in one process.

Usage: nordland_numpy_baseline.py REF.npy QUERY.npy L
Prints: top1@1 seconds peak_rss_mb
"""
import resource
import sys
import time

import numpy as np


def delta(x, L):
    v = -np.ones(L) / (L / 2)
    v[: L // 2] *= -1  # first half positive: np.convolve flips the kernel
    out = np.empty((x.shape[0], x.shape[1]))
    for d in range(x.shape[1]):
        out[:, d] = np.convolve(x[:, d], v, "same")
    zero = out.sum(axis=1) == 0
    out[zero] = x[zero]
    return out


def main():
    t0 = time.time()
    ref = np.load(sys.argv[1]).astype(np.float64)
    qry = np.load(sys.argv[2]).astype(np.float64)
    L = int(sys.argv[3])
    if L > 0:
        ref, qry = delta(ref, L), delta(qry, L)
    rn = ref / np.linalg.norm(ref, axis=1, keepdims=True)
    qn = qry / np.linalg.norm(qry, axis=1, keepdims=True)
    dist = 1.0 - rn @ qn.T  # [N_ref, N_qry], cosine distance as scipy's cdist
    match = np.argmin(dist, axis=0)
    top1 = np.mean(np.abs(match - np.arange(len(match))) <= 1)
    secs = time.time() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"{top1:.4f} {secs:.3f} {rss:.0f}")


if __name__ == "__main__":
    main()
