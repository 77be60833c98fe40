#!/usr/bin/env python3
"""selections.py DIR...: each run's selection log (OUT.selections.csv) as one line per
evaluation: episode, `*` where the run kept a new best, the set's success, then each part's.
A run's kept actor is its last `*`."""
import csv
import glob
import itertools
import sys

for d in sys.argv[1:]:
    for path in sorted(glob.glob(f"{d}/*.selections.csv")):
        print(path)
        rows = csv.DictReader(open(path, newline=""))
        # One evaluation: its parts' rows, then the set's own (a single map is only the set's).
        for episode, group in itertools.groupby(rows, key=lambda r: int(r["episode"])):
            *parts, whole = list(group)
            each = ", ".join(f"{p['set']} {100 * float(p['success']):.1f}" for p in parts)
            mark = "*" if whole["best"] == "1" else " "
            print(f"  {episode:>5} {mark} {100 * float(whole['success']):.1f}  {each}")
