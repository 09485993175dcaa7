#!/usr/bin/python3
"""Plots docs/time_vs_error.csv (written by pprt-time-vs-error): bake time against relative RMSE,
one panel per mesh and environment, one line per bounce cap, the levels marked along the adaptive
line.   bench/plot_time_vs_error.py [CSV] [-o PNG]   (defaults: docs/time_vs_error.{csv,png})"""
import argparse
import csv
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

root = Path(__file__).resolve().parents[1]
ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("csv", nargs="?", default=root / "docs" / "time_vs_error.csv", type=Path)
ap.add_argument("-o", "--out", default=None, type=Path)
args = ap.parse_args()
out = args.out or args.csv.with_suffix(".png")

rows = [r for r in csv.DictReader(open(args.csv)) if r["mesh"] != "bunny (full)"]  # the headline rows
meshes = list(dict.fromkeys(r["mesh"] for r in rows))
envs = list(dict.fromkeys(r["env"] for r in rows))
configs = list(dict.fromkeys(r["config"] for r in rows))
series = defaultdict(list)
for r in rows:
    series[(r["mesh"], r["env"], r["config"])].append((int(r["level"]), float(r["bake_ms"]) / 1e3, 100 * float(r["rel_rmse"])))

fig, axes = plt.subplots(len(meshes), len(envs), figsize=(4.2 * len(envs), 3.4 * len(meshes)), sharex=True, sharey=True,
                         squeeze=False)
for i, mesh in enumerate(meshes):
    for j, env in enumerate(envs):
        ax = axes[i][j]
        for config in configs:
            pts = sorted(series[(mesh, env, config)])
            if not pts:
                continue
            ax.plot([p[1] for p in pts], [max(p[2], 1e-3) for p in pts], marker="o", ms=3, lw=1.2, label=config)
            if config == "adaptive":
                for level, t, e in pts:
                    ax.annotate(f"L{level}", (t, max(e, 1e-3)), textcoords="offset points", xytext=(4, 2), fontsize=7)
        ax.axhline(2.0, color="0.5", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{mesh} / {env}", fontsize=9)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        if i == len(meshes) - 1:
            ax.set_xlabel("bake time [s]")
        if j == 0:
            ax.set_ylabel("rel. RMSE [%]")
axes[0][0].legend(title="bounce cap", fontsize=7, title_fontsize=7)
fig.suptitle("pprt: bake time against relative RMSE to a path-traced reference (2% dashed)", fontsize=10)
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"wrote {out}")
