#!/usr/bin/env python3
"""Prints the README's speed and accuracy tables from the benchmarks' CSVs, so every figure there
comes from a committed command: docs/bench/core_grey.csv and docs/bench/progressive.csv (written by
bench/run_all.sh) and docs/time_vs_error.csv (written by build/bench/pprt-time-vs-error).
   bench/readme_tables.py [--docs DIR]"""
import argparse
import csv
from pathlib import Path

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--docs", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
args = ap.parse_args()


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


core = {int(r["level"]): r for r in rows(args.docs / "bench" / "core_grey.csv")}
prog = {(r["cache"], r["overlap"], int(r["level"])): r for r in rows(args.docs / "bench" / "progressive.csv")}
print("| level | directions | rays traced | published (progressive) | one-shot bake | bake + save | transport | peak RSS |")
print("|---|---|---|---|---|---|---|---|")
for level in sorted(core):
    c, p = core[level], prog.get(("warm", "off", level))
    published = f"{float(p['published_ms']):,.0f} ms" if p else "–"
    print(f"| {level} | {int(c['cells']):,} | {int(c['rays_traced']):,} | {published} | {float(c['bake_ms']):,.0f} ms "
          f"| {float(c['bake_and_save_ms']):,.0f} ms | {float(c['transport_mib']):.1f} MiB | {float(c['peak_rss_mib']):.0f} MiB |")

print()
sweep = [r for r in rows(args.docs / "time_vs_error.csv") if r["mesh"] == "bunny (res2)" and r["env"] == "Eucalyptus Grove"]
configs = list(dict.fromkeys(r["config"] for r in sweep))
levels = sorted({int(r["level"]) for r in sweep})
err = {(int(r["level"]), r["config"]): 100 * float(r["rel_rmse"]) for r in sweep}
bake = {(int(r["level"]), r["config"]): float(r["bake_ms"]) / 1e3 for r in sweep}
print("| level | " + " | ".join(f"{c} %" for c in configs) + " | bake (b2) |")
print("|---|" + "---|" * len(configs) + "---|")
for level in levels:
    cells = " | ".join(f"{err[(level, c)]:.2f}" for c in configs)
    print(f"| {level} | {cells} | {bake[(level, 'b2')]:.2f} s |")
