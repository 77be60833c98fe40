#!/usr/bin/env python3
"""The recipe screen's summary table, from each variant's `navtui reproduce` output.

Usage: summary.py DIR[:E]=LABEL ...   (E: only experiment E of the study; DIR holds a study's table2.json, written by
`navtui reproduce --out DIR ... --held-out` or `navtui reproduce --collect --held-out --out DIR`).
DIR may be several directories joined by `+` (`recipe-avg+recipe-avg-s3`): one variant whose seeds
ran into different directories (every run's `*.config.toml` must then be the same file);
its maps' mean ± sd are taken over all their seeds.
Prints one Markdown row per variant: success (%) mean ± sd over its seeds on every map, the
mean over the five bundled maps, episodes and mean wall time per run (runs shared two
cores with each other and with builds: a cost indication, not a speed measurement). Reads only; the numbers
are reproduce's.
"""
import json
import sys

rows = []
maps = None


def sd(v):
    if len(v) < 2:
        return None
    m = sum(v) / len(v)
    return (sum((x - m) ** 2 for x in v) / (len(v) - 1)) ** 0.5


def experiments(paths, only):
    """experiment -> (its maps as reproduce wrote them, or merged over paths; its seeds)."""
    merged = {}
    configs = {}
    for path in paths:
        doc = json.load(open(f"{path}/table2.json"))
        global maps
        maps = maps or doc["maps"]
        if doc["maps"] != maps:
            sys.exit(f"{path}: its maps {doc['maps']} differ from {maps}")
        for e in doc["experiments"]:
            if only and e["experiment"] != int(only):
                continue
            for seed in e["seeds"]:
                cfg = open(f"{path}/exp{e['experiment']}-seed{seed['seed']}.config.toml").read()
                # --threads2 changes no result (tests/train.rs): a run on two threads is the same run.
                cfg = cfg.replace("parallel_update = true", "parallel_update = false")
                first = configs.setdefault(e["experiment"], (path, cfg))
                if cfg != first[1]:
                    sys.exit(f"{path}: seed {seed['seed']}'s config differs from {first[0]}'s")
            if e["experiment"] in merged:
                merged[e["experiment"]][1].extend(e["seeds"])
            else:
                merged[e["experiment"]] = (e["maps"], list(e["seeds"]))
    if len(paths) > 1:
        for x, (ms, seeds) in merged.items():
            if len({s["seed"] for s in seeds}) != len(seeds):
                sys.exit(f"{'+'.join(paths)}: experiment {x} has a seed twice")
            for i, m in enumerate(ms):
                v = [s["maps"][i][0] for s in seeds]
                m["success"] = {"mean": sum(v) / len(v), "sd": sd(v), "values": v}
    return merged


for arg in sys.argv[1:]:
    path, label = arg.split("=", 1)
    path, _, only = path.partition(":")
    for x, (ms, seeds) in experiments(path.split("+"), only).items():
        cells = []
        for m in ms:
            s = m["success"]
            sdv = "" if s["sd"] is None else f" ± {100 * s['sd']:.1f}"
            cells.append(f"{100 * s['mean']:.1f}{sdv}")
        bundled = [m["success"]["mean"] for m in ms if not m["map"].startswith("gen:")]
        wall = sum(s["wall_time_s"] for s in seeds) / len(seeds)
        episodes = ", ".join(sorted({str(s["episodes"]) for s in seeds}))
        rows.append(
            f"| {label} | {len(seeds)} | {episodes} | " + " | ".join(cells)
            + f" | {100 * sum(bundled) / len(bundled):.1f} | {wall / 60:.0f} |"
        )
print("| variant | seeds | episodes | " + " | ".join(maps) + " | mean of 5 | min/run |")
print("|---|---|---|" + "---|" * (len(maps) + 2))
print("\n".join(rows))
