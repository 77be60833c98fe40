#!/usr/bin/env python3
"""The recipe screen's summary table, from each variant's `navtui reproduce` output.

Usage: summary.py DIR[:E]=LABEL ...   (E: only experiment E of the study; DIR holds a study's table2.json, written by
`navtui reproduce --out DIR ... --held-out` or `navtui reproduce --collect --held-out --out DIR`).
Prints one Markdown row per variant: success (%) mean ± sd over its seeds on every map, the
mean over the five bundled maps, episodes and mean wall time per run (runs shared two
cores with each other and with builds: a cost indication, not a speed measurement). Reads only; the numbers
are reproduce's.
"""
import json
import sys

rows = []
maps = None
for arg in sys.argv[1:]:
    path, label = arg.split("=", 1)
    path, _, only = path.partition(":")
    doc = json.load(open(f"{path}/table2.json"))
    maps = maps or doc["maps"]
    if doc["maps"] != maps:
        sys.exit(f"{path}: its maps {doc['maps']} differ from {maps}")
    for e in doc["experiments"]:
        if only and e["experiment"] != int(only):
            continue
        cells = []
        for m in e["maps"]:
            s = m["success"]
            sd = "" if s["sd"] is None else f" ± {100 * s['sd']:.1f}"
            cells.append(f"{100 * s['mean']:.1f}{sd}")
        bundled = [m["success"]["mean"] for m in e["maps"] if not m["map"].startswith("gen:")]
        seeds = e["seeds"]
        wall = sum(s["wall_time_s"] for s in seeds) / len(seeds)
        episodes = ", ".join(sorted({str(s["episodes"]) for s in seeds}))
        rows.append(
            f"| {label} | {len(seeds)} | {episodes} | " + " | ".join(cells)
            + f" | {100 * sum(bundled) / len(bundled):.1f} | {wall / 60:.0f} |"
        )
print("| variant | seeds | episodes | " + " | ".join(maps) + " | mean of 5 | min/run |")
print("|---|---|---|" + "---|" * (len(maps) + 2))
print("\n".join(rows))
