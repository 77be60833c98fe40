#!/usr/bin/env python3
"""demos.py BASE.csv RUN.csv [SPAN]: a run with train.demos against a run without, per SPAN
episodes (500 by default): the share of the actor's own episodes that reach the target and
their saturation (the `saturated` column: steps whose noiseless action is within 0.01 of +-1),
beside the base run's. A demonstration is a row whose noise column reads 0 (no schedule of
these runs falls below 0.05)."""
import csv
import sys


def rows(path):
    return list(csv.DictReader(open(path)))


def reach(rs):
    return 100.0 * sum(r["outcome"] == "reach" for r in rs) / max(1, len(rs))


def sat(rs):
    return sum(float(r["saturated"]) for r in rs) / max(1, len(rs))


base, run = rows(sys.argv[1]), rows(sys.argv[2])
span = int(sys.argv[3]) if len(sys.argv) > 3 else 500
print("| episodes | demonstrations | actor's episodes: reach % | saturated | base: reach % | saturated |")
print("|---|---|---|---|---|---|")
for lo in range(0, min(len(base), len(run)), span):
    part = run[lo:lo + span]
    own = [r for r in part if float(r["noise"]) != 0.0]
    b = base[lo:lo + len(part)]
    print(f"| {lo}–{lo + len(part)} | {len(part) - len(own)} | {reach(own):.1f} | {sat(own):.2f} | {reach(b):.1f} | {sat(b):.2f} |")
