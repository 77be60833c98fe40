#!/usr/bin/env python3
"""The README's precision parity table from the files beside this script: per map, the
selected actor's success (%) on `navtui eval --no-ui --map all --seed 0` as mean ± sd over
seeds (per-seed values in brackets), for the selected and the last actors, the training
success over the last 500 episodes, the episode each actor was selected at, and the steps/s
of each run (both cores were busy)."""
import json, os, re, statistics as st
d = os.path.dirname(os.path.abspath(__file__))
maps = ['Env-1', 'Env-2', 'Env-3', 'Env-4', 'random20']
rows = []
for prec, kind in [(p, k) for k in ('', '.last') for p in ('f32', 'bf16')]:
    per = {m: [] for m in maps}
    sel = []; wall = []; steps = []; tr = []
    for s in (1, 2, 3, 4):
        f = f'{d}/{prec}-seed{s}{kind}.eval.json'
        if not os.path.exists(f): continue
        j = json.load(open(f))
        for m in j['maps']: per[m['map']].append(100 * m['success'])
        t = open(f'{d}/{prec}-seed{s}.toml').read()

        sel.append(int(re.search(r'at_episode = (\d+)', t).group(1)))
        log = open(f'{d}/{prec}-seed{s}.log').read()
        mm = re.search(r'finished after \d+ episodes \((\d+) steps, \d+ updates, (\d+) s\)', log)
        steps.append(int(mm.group(1))); wall.append(int(mm.group(2)))
        rowsc = [l.split(',') for l in open(f'{d}/{prec}-seed{s}.csv').read().split('\n')[1:] if l]
        last = rowsc[-500:]
        tr.append(100 * sum(r[5] == 'reach' for r in last) / len(last))
    if not sel: continue
    cells = []
    for m in maps:
        v = per[m]
        sd = st.stdev(v) if len(v) > 1 else 0
        cells.append(f"{st.mean(v):.1f} ± {sd:.1f} ({' / '.join(f'{x:.1f}' for x in v)})")
    trs = f"{st.mean(tr):.1f} ± {(st.stdev(tr) if len(tr) > 1 else 0):.1f} ({' / '.join(f'{x:.1f}' for x in tr)})"
    label = f"{prec}, {'selected' if kind == '' else 'last'} actor"
    print(f"| {label} | {' | '.join(cells)} | {trs} | {' / '.join(map(str, sel))} | {' / '.join(f'{s/w:.0f}' for s, w in zip(steps, wall))} |")
