#!/usr/bin/env python3
"""Compare two folders of experiment outputs, wall-time columns aside.

usage: tools/compare_results.py OLD NEW    (exit 0 and "identical" when they agree)
Every CSV is compared cell by cell with the wall-time columns (names matching WALL) dropped;
report.md lines are compared with the table columns headed by a wall time dropped and the
sentences that quote wall times (or speed ratios drawn from them) masked whole; meta.json is
compared without its provenance and experiment path. Plots (SVG/PNG) are drawn from these files
and are not compared.
"""
import csv, json, os, re, sys

WALL = re.compile(r"wall|time_ms|seconds|elapsed", re.I)

def csv_rows(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if not WALL.search(h)]
    return [[r[i] if i < len(r) else "" for i in keep] for r in rows]

def report_lines(path):
    """report.md with wall-time table columns dropped and numbers masked in timing sentences."""
    out, drop = [], []
    for line in open(path):
        line = line.rstrip("\n")
        if line.startswith("|"):
            cells = line.split("|")
            if not drop and not set(line) <= set("|-: "):
                drop = [i for i, c in enumerate(cells) if WALL.search(c) or c.strip() in ("wall", "time")]
            line = "|".join(c for i, c in enumerate(cells) if i not in drop)
        else:
            drop = []
            if WALL.search(line) or "faster" in line or "slower" in line:
                line = "<a sentence on wall time>"
        out.append(line)
    return out

def meta(path):
    m = json.load(open(path))
    m.pop("provenance", None)
    m.pop("experiment_file", None)
    return m

def main(old, new):
    bad = 0
    for root, _, files in os.walk(old):
        for name in sorted(files):
            a = os.path.join(root, name)
            b = os.path.join(new, os.path.relpath(a, old))
            if not os.path.exists(b):
                print("missing", b); bad += 1; continue
            if name.endswith(".csv"):
                same = csv_rows(a) == csv_rows(b)
            elif name == "report.md":
                same = report_lines(a) == report_lines(b)
            elif name == "meta.json":
                same = meta(a) == meta(b)
            else:
                continue
            if not same:
                print("DIFFERS", os.path.relpath(a, old)); bad += 1
    print("compared", old, new, ":", "identical" if bad == 0 else f"{bad} differ")
    return 1 if bad else 0

sys.exit(main(sys.argv[1], sys.argv[2]))
