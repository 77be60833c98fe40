#!/usr/bin/env python3
"""Each episode's end under a policy against the planner's on the same episodes.

Usage: breakdown.py POLICY_TRACE PLANNER_TRACE
Both traces from `navtui eval --no-ui --map M --seed S --trace FILE` on the same map, seed and
episode count (the policy's with `--policy P`, the other's with `--controller planner`), so
episode k is the same start, target and map in both. Prints a count per (policy's end, when,
planner's end): "early" is within the first 20 steps (100 units of travel). An episode the
planner ends in a collision is one its search could not solve (`ceiling`: unsolvable or
undecided); the ones it reaches and the policy does not are the failures a better policy
could remove. Reads only; the numbers are navtui's.
"""
import json
import sys
from collections import Counter

EARLY = 20


def ends(path):
    """episode -> (event, steps) of its last step."""
    out = {}
    for line in open(path):
        d = json.loads(line)
        if d["type"] == "step":
            out[d["episode"]] = (d["event"], d["t"])
    return out


policy, planner = ends(sys.argv[1]), ends(sys.argv[2])
if policy.keys() != planner.keys():
    sys.exit("the traces hold different episodes")
counts = Counter()
for k, (event, t) in policy.items():
    when = "" if event == "reach" else ("early" if t <= EARLY else "late")
    counts[(event, when, planner[k][0])] += 1
n = len(policy)
print("| policy | when | planner | episodes | share |")
print("|---|---|---|---|---|")
for (event, when, plan), v in sorted(counts.items()):
    print(f"| {event} | {when} | {plan} | {v} | {100 * v / n:.1f} % |")
avoidable = sum(v for (e, _, p), v in counts.items() if e != "reach" and p == "reach")
print(f"\n{n} episodes; the planner reaches {avoidable} that the policy does not "
      f"({100 * avoidable / n:.1f} points)")
