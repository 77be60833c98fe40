#!/usr/bin/env python3
"""Where on the vehicle, and seen or not, a policy's avoidable collisions happen.

Usage: collisions.py POLICY_TRACE PLANNER_TRACE
The traces as for breakdown.py (`navtui eval --no-ui --map M --seed S --trace FILE`, the same
episodes under the policy and under `--controller planner`). For each episode the policy ends in
a collision after more than 20 steps and the planner reaches (the avoidable late collisions),
it finds the obstacle the last step ran into and reports:
- the part of the vehicle that touched it: points on the 20 x 10 box's outline at the pose after
  the step that lie inside the obstacle (front: the 10-unit front edge; side; rear);
- the obstacle's bearing from the vehicle's centre, relative to its heading, at the pose before
  that step: the laser fans over -90 ... +90 degrees, so beyond that it was out of sight; within
  it, whether a beam either side of that bearing read it (seen) or it lay between the beams;
- the last 3 actions: turning hard (|action| >= 0.95, one sign) away from it or towards it, or
  gentle, with the target on the obstacle's side (within 90 degrees of the heading, the same
  side) or elsewhere.
Reads only; geometry in plain Python (approximate: outline sampled every 0.5 units). On a single map it also counts
the obstacle struck (its index in the map's list, or the border).
"""
import json
import math
import sys
from collections import Counter

EARLY = 20
LENGTH, WIDTH = 20.0, 10.0


def episodes(path):
    eps, cur = {}, None
    for line in open(path):
        d = json.loads(line)
        if d["type"] == "episode":
            cur = {"head": d, "steps": []}
            eps[d["episode"]] = cur
        else:
            cur["steps"].append(d)
    return eps


def inside(ob, p, size):
    x, y = p
    if ob is None:  # the border
        return not (0.0 < x < size[0] and 0.0 < y < size[1])
    if ob["shape"] == "circle":
        return math.hypot(x - ob["x"], y - ob["y"]) <= ob["r"]
    cx, cy = ob["x"] + ob["w"] / 2, ob["y"] + ob["h"] / 2
    a = -math.radians(ob.get("angle", 0.0))
    dx, dy = x - cx, y - cy
    lx, ly = dx * math.cos(a) - dy * math.sin(a), dx * math.sin(a) + dy * math.cos(a)
    return abs(lx) <= ob["w"] / 2 and abs(ly) <= ob["h"] / 2


def nearest(ob, p, size):
    """The obstacle's (or the border's) point nearest to p."""
    x, y = p
    if ob is None:
        cands = [(0.0, y), (size[0], y), (x, 0.0), (x, size[1])]
        return min(cands, key=lambda q: math.hypot(q[0] - x, q[1] - y))
    if ob["shape"] == "circle":
        d = math.hypot(x - ob["x"], y - ob["y"]) or 1e-9
        return (ob["x"] + (x - ob["x"]) * ob["r"] / d, ob["y"] + (y - ob["y"]) * ob["r"] / d)
    cx, cy = ob["x"] + ob["w"] / 2, ob["y"] + ob["h"] / 2
    a = math.radians(ob.get("angle", 0.0))
    dx, dy = x - cx, y - cy
    lx = dx * math.cos(-a) - dy * math.sin(-a)
    ly = dx * math.sin(-a) + dy * math.cos(-a)
    lx = max(-ob["w"] / 2, min(ob["w"] / 2, lx))
    ly = max(-ob["h"] / 2, min(ob["h"] / 2, ly))
    return (cx + lx * math.cos(a) - ly * math.sin(a), cy + lx * math.sin(a) + ly * math.cos(a))


def outline():
    """Points on the box's outline in its own frame, each with its part's name."""
    pts = []
    n = int(LENGTH / 0.5)
    for i in range(n + 1):
        x = -LENGTH / 2 + i * 0.5
        pts.append(((x, WIDTH / 2), "side"))
        pts.append(((x, -WIDTH / 2), "side"))
    m = int(WIDTH / 0.5)
    for i in range(m + 1):
        y = -WIDTH / 2 + i * 0.5
        pts.append(((LENGTH / 2, y), "front"))
        pts.append(((-LENGTH / 2, y), "rear"))
    return pts


OUTLINE = outline()
GAPS = []


def world(pose, local):
    x, y, h = pose
    lx, ly = local
    return (x + lx * math.cos(h) - ly * math.sin(h), y + lx * math.sin(h) + ly * math.cos(h))


def analyse(ep):
    head, steps = ep["head"], ep["steps"]
    # Traces since session 14 name their layouts; the ranges are read below as range / 150.
    ranges = head.get("obs_layout", {}).get("ranges", "linear")
    if ranges != "linear":
        sys.exit(f"a trace of sim.range_inputs = {ranges!r}: take it in a linear simulator (the default)")
    size = head["size"]
    obstacles = head["obstacles"] + [None]
    after = steps[-1]["pose"]
    before = steps[-2]["pose"] if len(steps) > 1 else head["start"]
    hits = Counter()
    hit_ob = Counter()
    for k, ob in enumerate(obstacles):
        for local, part in OUTLINE:
            if inside(ob, world(after, local), size):
                hits[part] += 1
                hit_ob[k] += 1
    if not hit_ob:  # the sweep caught it mid-step: the nearest obstacle to the end pose
        k = min(
            range(len(obstacles)),
            key=lambda j: math.dist(nearest(obstacles[j], after[:2], size), after[:2]),
        )
        part = "swept"
    else:
        k = hit_ob.most_common(1)[0][0]
        part = "front" if hits["front"] else ("rear" if hits["rear"] and not hits["side"] else "side")
    q = nearest(obstacles[k], before[:2], size)
    bearing = math.degrees(math.atan2(q[1] - before[1], q[0] - before[0]) - before[2])
    bearing = (bearing + 180.0) % 360.0 - 180.0
    acts = [s["action"] for s in steps[-3:]]
    if all(abs(a) >= 0.95 for a in acts) and len({a > 0 for a in acts}) == 1:
        lock = "turning hard away" if (bearing > 0) != (acts[0] > 0) else "turning hard towards it"
    else:
        tb = math.degrees(
            math.atan2(head["target"][1] - before[1], head["target"][0] - before[0]) - before[2]
        )
        tb = (tb + 180.0) % 360.0 - 180.0
        same_side = (tb > 0) == (bearing > 0) and abs(tb) < 90.0
        lock = "gentle, target on the obstacle's side" if same_side else "gentle, target elsewhere"
    seen = "in the fan" if abs(bearing) <= 90.0 else "behind the fan"
    # What the laser read before the step along the two beams either side of the obstacle's
    # nearest point: one of them within 10 units of that point's distance (seen), or not (it
    # fell between the beams: a corner or a thin end). The beams: obs[:n] over -90 ... +90
    # degrees, ranges / 150 (navtui's defaults, which these traces use).
    obs = steps[-2]["obs"] if len(steps) > 1 else head["obs"]
    n_beams = len(obs) - 3
    gap = math.dist(q, before[:2])
    if seen == "in the fan":
        f = (bearing + 90.0) / (180.0 / (n_beams - 1))
        near = {max(0, min(n_beams - 1, int(math.floor(f)) + d)) for d in (0, 1)}
        seen = "seen" if min(obs[i] for i in near) * 150.0 <= gap + 10.0 else "between beams"
    GAPS.append(gap)
    return part, seen, lock, "border" if obstacles[k] is None else f"{k} ({obstacles[k]['shape']})"


policy, planner = episodes(sys.argv[1]), episodes(sys.argv[2])
if policy.keys() != planner.keys():
    sys.exit("the traces hold different episodes")
rows = Counter()
struck = Counter()
maps = set()
n = 0
for k, ep in sorted(policy.items()):
    last = ep["steps"][-1]
    if last["event"] != "collision" or last["t"] <= EARLY:
        continue
    if planner[k]["steps"][-1]["event"] != "reach":
        continue
    n += 1
    part, seen, lock, what = analyse(ep)
    rows[(part, seen, lock)] += 1
    struck[what] += 1
    maps.add(ep["head"]["map"])
print(f"{n} avoidable late collisions (policy collides after step {EARLY}, the planner reaches)")
print("| part touching | obstacle before the step | last 3 actions | episodes |")
print("|---|---|---|---|")
for (part, seen, lock), v in sorted(rows.items(), key=lambda kv: -kv[1]):
    print(f"| {part} | {seen} | {lock} | {v} |")
if GAPS:
    g = sorted(GAPS)
    print(f"\nthe obstacle's nearest point from the centre before the step: {g[0]:.1f} to {g[-1]:.1f} units, "
          f"median {g[len(g) // 2]:.1f} (the body reaches 5 to the sides and 10 ahead)")
# On one map (not generated ones, each episode its own), which obstacle: its index in the map's
# list of obstacles (0-based), or the border.
if len(maps) == 1:
    print("\nby obstacle struck: " + ", ".join(f"{w}: {v}" for w, v in struck.most_common()))
