#!/usr/bin/env python3
"""How well a run's auxiliary critic head predicts its target, from its checkpoint (pure Python).

    python3 results/recipe/aux_fit.py RUN.ckpt.safetensors [SAMPLES]

For SAMPLES (default 256) transitions spread evenly over the checkpoint's replay memory: the
head's output A(s, a) (the critic's second output, `train.ddpg.aux_clearance` > 0) against
its target c, the nearest gap of the next scan on the log scale (`RangeScale::min_log_gap`,
recomputed here from the next observation and the config's body and laser), and against the
best constant (c's mean): the RMS errors, the correlation, and both restricted to samples
whose target is near a wall (c < 0.3, a gap under ~12 units).
"""
import json
import math
import sys

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from dead_units import load  # noqa: E402


def edges(beams, fov_deg, length, width):
    out = []
    for k in range(beams):
        a = math.radians(-fov_deg / 2 + k * fov_deg / (beams - 1)) if beams > 1 else 0.0
        c, s = abs(math.cos(a)), abs(math.sin(a))
        e = min(length / 2 / c if c > 1e-12 else math.inf, width / 2 / s if s > 1e-12 else math.inf)
        out.append(e)
    return out


def value(cfg_text, key, default):
    for line in cfg_text.splitlines():
        if line.split("=")[0].strip() == key:
            return line.split("=", 1)[1].strip().strip('"')
    return default


def main():
    path = sys.argv[1]
    samples = int(sys.argv[2]) if len(sys.argv) > 2 else 256
    head, meta, tensor = load(path)
    nv = json.loads(meta["navtui"])
    cfg = nv["config"]
    beams = int(value(cfg, "beams", 20))
    max_range = float(value(cfg, "max_range", 150.0))
    fov = float(value(cfg, "fov_deg", 180.0))
    length, width = float(value(cfg, "agent_length", 20.0)), float(value(cfg, "agent_width", 10.0))
    log_layout = value(cfg, "range_inputs", "linear") == "log_clearance"
    if value(cfg, "critic_norm", "none") != "none":
        sys.exit(f"{path}: a layer-normalised critic, which this script does not run")
    es = edges(beams, fov, length, width)
    spans = [math.log1p((max_range - e) / 10.0) for e in es]
    out_layer = max(int(k.split(".")[2]) for k in head if k.startswith("critic.trunk."))
    if head[f"critic.trunk.{out_layer}.weight"]["shape"][0] != 2:
        sys.exit(f"{path}: the critic has no auxiliary head (train.ddpg.aux_clearance is 0)")
    filled = min(head["replay.obs"]["shape"][0], int(json.loads(nv["state"])["replay_len"]))
    rows = [i * filled // samples for i in range(samples)]
    obs, act, nxt = tensor("replay.obs", rows), tensor("replay.act", rows), tensor("replay.next", rows)
    slope = 0.01 if value(cfg, "critic_activation", "relu") == "leaky_relu" else 0.0
    xs = [o + a + [1.0] for o, a in zip(obs, act)]
    ks = sorted({int(k.split(".")[2]) for k in head if k.startswith("critic.trunk.")})
    for k in ks:
        w, b = tensor(f"critic.trunk.{k}.weight"), tensor(f"critic.trunk.{k}.bias")
        ys = [[sum(wi * xi for wi, xi in zip(row, x)) + bi for row, bi in zip(w, b)] for x in xs]
        if k != ks[-1]:
            ys = [[v if v > 0 else slope * v for v in y] for y in ys]
        xs = ys
    pred = [y[1] for y in xs]
    target = []
    for n in nxt:
        g = 1.0
        for i in range(beams):
            if log_layout:
                g = min(g, n[i])
            else:
                gap = min(max(n[i] * max_range - es[i], 0.0), max_range - es[i])
                g = min(g, math.log1p(gap / 10.0) / spans[i])
        target.append(g)
    mean = sum(target) / len(target)

    def rms(p, t):
        return (sum((a - b) ** 2 for a, b in zip(p, t)) / len(t)) ** 0.5

    def corr(p, t):
        mp, mt = sum(p) / len(p), sum(t) / len(t)
        cov = sum((a - mp) * (b - mt) for a, b in zip(p, t))
        vp = sum((a - mp) ** 2 for a in p)
        vt = sum((b - mt) ** 2 for b in t)
        return cov / math.sqrt(vp * vt) if vp > 0 and vt > 0 else float("nan")

    print(f"{path}: {samples} replay transitions of {filled}")
    print(f"  all: target mean {mean:.4f}, RMS error {rms(pred, target):.4f} (constant: {rms([mean] * len(target), target):.4f}), correlation {corr(pred, target):.3f}")
    near = [(p, t) for p, t in zip(pred, target) if t < 0.3]
    if near:
        p, t = [a for a, _ in near], [b for _, b in near]
        print(f"  target < 0.3 ({len(near)}): RMS error {rms(p, t):.4f} (constant: {rms([mean] * len(t), t):.4f}), correlation {corr(p, t):.3f}")


main()
