#!/usr/bin/env python3
"""A numpy model of Haar coefficient selection on a dense .pprt (docs/design.md, "Compact transport").

Ranks every coefficient of the transport by |c| * support**alpha (support = cells under the
coefficient), keeps the top fraction under one threshold for the whole transport, and prints the
relative RMSE of the relit radiance against the dense relight under three maps, for several alpha.
Reads the maps from $PPRT_DATA_DIR/envmaps (default ../shared/data).

    bench/model_haar_weights.py T.pprt [--keep 0.25] [--alphas 0,0.25,0.5,0.75,1]
"""
import argparse
import os
from pathlib import Path

import numpy as np

import pprt


def haar_rows(x, level):
    """Orthonormal non-standard Haar of each face of each row (rows x 6*4^level, Morton order)."""
    n = 4**level
    x = x.reshape(x.shape[0], 6, n).astype(np.float64)
    out = np.zeros_like(x)
    cur = x
    for l in range(level - 1, -1, -1):
        g = cur.reshape(x.shape[0], 6, 4**l, 4)
        a, b, c, d = g[..., 0], g[..., 1], g[..., 2], g[..., 3]
        out[:, :, 4**l : 4 ** (l + 1)] = np.stack([a - b + c - d, a + b - c - d, a - b - c + d], -1).reshape(
            x.shape[0], 6, 3 * 4**l) / 2
        cur = (a + b + c + d) / 2
    out[:, :, 0] = cur[:, :, 0]
    return out.reshape(x.shape[0], 6 * n)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("transport")
    ap.add_argument("--keep", type=float, default=0.25, help="fraction of the coefficients kept")
    ap.add_argument("--alphas", default="0,0.25,0.5,0.75,1")
    a = ap.parse_args()
    data = Path(os.environ.get("PPRT_DATA_DIR", "../shared/data")) / "envmaps"
    print(f"maps from {data}")
    t = pprt.Transport.load(a.transport)
    if t.channels != 1:
        raise SystemExit("a grey transport, please")
    T = t.to_numpy()[0]
    level, n = t.level, 4**t.level
    C = haar_rows(T, level)
    levels = np.zeros(n, int)
    for l in range(level):
        levels[4**l : 4 ** (l + 1)] = l
    support = np.tile(4.0 ** (level - levels), 6)
    maps = {"rnl": "rnl_cross.hdr", "stpeters": "stpeters_cross.hdr", "grace": "grace_cross.hdr"}
    lights = {k: np.asarray(pprt.Environment.load(data / f).project(level)).reshape(-1, 3) for k, f in maps.items()}
    light_c = {k: haar_rows(L.T, level).T for k, L in lights.items()}
    ref = {k: T @ L for k, L in lights.items()}
    keep = int(a.keep * C.size)
    print(f"{t.vertex_count} vertices, level {level}: keeping {a.keep:.2%} of the coefficients")
    for alpha in (float(x) for x in a.alphas.split(",")):
        importance = np.abs(C) * support**alpha
        threshold = np.partition(importance.ravel(), -keep)[-keep]
        kept = np.where(importance >= threshold, C, 0.0)
        errs = [np.linalg.norm(kept @ light_c[k] - ref[k]) / np.linalg.norm(ref[k]) * 100 for k in maps]
        print(f"alpha {alpha:4.2f}: " + "  ".join(f"{k} {e:.3f}%" for k, e in zip(maps, errs)))


if __name__ == "__main__":
    main()
