#!/usr/bin/env python3
"""A table row per controller from `navtui eval --no-ui --json` outputs, mean ± sd over seeds.

Usage: evals.py LABEL=ALL1.json,HELD1.json[;ALL2.json,HELD2.json...] ...
Each seed is a pair: the `--map all --seed 0` document (the five bundled maps) and the
`--map gen:mixed --seed 0` one (the held-out maps). Prints a Markdown row per label: success (%)
on each map, the held-out maps, and the mean of the five bundled maps. Reads only.
"""
import json
import sys

MAPS = ["Env-1", "Env-2", "Env-3", "Env-4", "random20"]


def sd(v):
    if len(v) < 2:
        return None
    m = sum(v) / len(v)
    return (sum((x - m) ** 2 for x in v) / (len(v) - 1)) ** 0.5


def cell(v):
    m = sum(v) / len(v)
    s = sd(v)
    return f"{m:.1f}" if s is None else f"{m:.1f} ± {s:.1f}"


for arg in sys.argv[1:]:
    label, seeds = arg.split("=", 1)
    per = {m: [] for m in MAPS + ["gen:mixed"]}
    for pair in seeds.split(";"):
        all_path, held_path = pair.split(",")
        doc = {r["map"]: r for r in json.load(open(all_path))["maps"]}
        for m in MAPS:
            per[m].append(100 * doc[m]["success"])
        held = json.load(open(held_path))["maps"]
        if len(held) != 1 or held[0]["episodes"] != 500 or held[0]["seed"] != 0:
            sys.exit(f"{held_path}: not the 500 held-out episodes of seed 0")
        per["gen:mixed"].append(100 * held[0]["success"])
    five = [sum(per[m][i] for m in MAPS) / 5 for i in range(len(per["Env-1"]))]
    n = len(five)
    print(f"| {label} | {n} | " + " | ".join(cell(per[m]) for m in MAPS + ["gen:mixed"])
          + f" | {sum(five) / n:.1f} |")
