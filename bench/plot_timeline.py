#!/usr/bin/python3
"""Plots a pprt-cluster timeline (the paper's Figure 7): one row per rank, the busy intervals of each
pass, red ticks at the levels' publications.
   bench/plot_timeline.py PREFIX [-o PNG] [--title TEXT]
reads PREFIX.csv (rank,level,pass,bounce,start_ms,end_ms) and, when it exists, PREFIX.levels.csv
(level,directions,mode,published_ms), both written by pprt-cluster (--timeline PREFIX, default
OUTPUT.timeline); writes PREFIX.png unless -o says otherwise."""
import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

# pass -> (colour, legend label); light grey = trace/DS on workers, black = DS+IR on the master,
# dark blue = IR on workers, orange = broadcasts.
PASSES = {
    "trace": ("#c8c8c8", "trace (workers)"),
    "ds": ("#969696", "DS rows"),
    "ir": ("#283c8c", "IR (workers)"),
    "master-ir": ("#000000", "DS+IR (master)"),
    "bcast": ("#e68c1e", "broadcast"),
    "assemble": ("#78aa5a", "assemble"),
    "publish": ("#3c8c3c", "publish"),
}
OTHER = "#b478c8"

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("prefix", type=Path, help="the timeline prefix (PREFIX.csv, PREFIX.levels.csv)")
ap.add_argument("-o", "--out", type=Path, default=None, help="PNG to write (default: PREFIX.png)")
ap.add_argument("--title", default=None)
args = ap.parse_args()
timeline, levels = Path(f"{args.prefix}.csv"), Path(f"{args.prefix}.levels.csv")
out = args.out or Path(f"{args.prefix}.png")


def read(path, columns):
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        sys.exit(f"plot_timeline.py: {path}: cannot read: {e.strerror}")
    if rows and not set(columns) <= set(rows[0]):
        sys.exit(f"plot_timeline.py: {path}: expected the columns {', '.join(columns)}")
    try:
        return [{k: (r[k] if k in ("pass", "mode") else float(r[k])) for k in columns} for r in rows]
    except (TypeError, ValueError) as e:
        sys.exit(f"plot_timeline.py: {path}: bad value ({e})")


intervals = read(timeline, ["rank", "level", "pass", "start_ms", "end_ms"])
pubs = []
if levels.exists():
    pubs = read(levels, ["level", "directions", "mode", "published_ms"])
else:  # e.g. a timeline CSV kept without its levels CSV
    print(f"plot_timeline.py: no {levels}: the publications are not marked", file=sys.stderr)
if not intervals:
    sys.exit(f"plot_timeline.py: {timeline}: no intervals")
ranks = int(max(i["rank"] for i in intervals)) + 1
tmax = max([i["end_ms"] for i in intervals] + [p["published_ms"] for p in pubs] + [1.0])
seconds = tmax >= 2000
scale = 1e-3 if seconds else 1.0

fig, ax = plt.subplots(figsize=(14, 1.5 + 0.55 * ranks))
for r in range(ranks):
    spans = [i for i in intervals if int(i["rank"]) == r]
    for name in dict.fromkeys(i["pass"] for i in spans):
        bars = [(i["start_ms"] * scale, max(i["end_ms"] - i["start_ms"], 0) * scale) for i in spans if i["pass"] == name]
        ax.broken_barh(bars, (r - 0.4, 0.8), facecolors=PASSES.get(name, (OTHER,))[0])
for k, p in enumerate(pubs):
    x = p["published_ms"] * scale
    ax.axvline(x, ymin=0, ymax=1, color="#d21e1e", lw=1)
    ax.annotate(f"L{int(p['level'])} {p['published_ms']:.0f} ms", (x, -0.5 - 0.35 * (k % 2)), color="#d21e1e",
                fontsize=8, ha="left", va="bottom", xytext=(2, 0), textcoords="offset points")
ax.set_yticks(range(ranks), ["master" if r == 0 else f"rank {r}" for r in range(ranks)])
ax.set_ylim(ranks - 0.5, -1.3)  # rank 0, the master, on top; room above it for the publication labels
ax.set_xlim(0, tmax * scale * 1.01)
ax.set_xlabel("time since the start (s)" if seconds else "time since the start (ms)")
ax.grid(axis="x", color="#e1e1eb")
modes = "/".join(dict.fromkeys(p["mode"] for p in pubs))
levels_run = sorted({int(i["level"]) for i in intervals})
ax.set_title(args.title or f"pprt-cluster{' ' + modes if modes else ''}, {ranks} rank{'s' if ranks > 1 else ''}, "
             f"levels {levels_run[0]}-{levels_run[-1]}")
used = dict.fromkeys(i["pass"] for i in intervals)
ax.legend(handles=[Patch(color=c, label=label) for name, (c, label) in PASSES.items() if name in used],
          loc="upper center", bbox_to_anchor=(0.5, -0.25 if ranks < 4 else -0.12), ncol=7, frameon=False, fontsize=9)
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"wrote {out}")
