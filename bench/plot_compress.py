#!/usr/bin/python3
"""Plots pprt-bench-compress's CSV: size (% of the dense floats) against relative RMSE of the relit
radiance (log-log), one panel per mesh and level, one curve per map and form (Haar; SH orders when
the CSV has them).
   bench/plot_compress.py CSV [-o PNG]"""
import argparse
import csv
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {"rnl": "#283c8c", "stpeters": "#c0392b", "grace": "#e68c1e"}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv")
    ap.add_argument("-o", "--output")
    a = ap.parse_args()
    rows = list(csv.DictReader(open(a.csv)))
    panels = sorted({(r["mesh"], int(r["level"])) for r in rows})
    cols = min(2, len(panels))
    rows_n = (len(panels) + cols - 1) // cols
    fig, axes = plt.subplots(rows_n, cols, figsize=(5.6 * cols, 4.4 * rows_n), squeeze=False)
    for ax, (mesh, level) in zip(axes.ravel(), panels):
        curves = defaultdict(list)
        for r in rows:
            if r["mesh"] == mesh and int(r["level"]) == level and r["form"] != "dense" and float(r["rel_rmse_pct"]) > 0:
                form = "haar" if r["form"] == "haar" else "SH orders 2-10"
                curves[(form, r["map"])].append((float(r["size_pct"]), float(r["rel_rmse_pct"])))
        for (form, m), pts in sorted(curves.items()):
            pts.sort()
            ax.plot(*zip(*pts), "o-" if form == "haar" else "s--", color=COLOURS.get(m, "k"), ms=3,
                    label=f"{form} {m}")
        vertices = next(r["vertices"] for r in rows if r["mesh"] == mesh and int(r["level"]) == level)
        ax.set(xscale="log", yscale="log", xlabel="size, % of dense float32", ylabel="relative RMSE vs dense, %",
               title=f"{Path(mesh).stem}, level {level} ({vertices} vertices)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = a.output or str(Path(a.csv).with_suffix(".png"))
    fig.savefig(out, dpi=110)
    print("wrote", out)


if __name__ == "__main__":
    main()
