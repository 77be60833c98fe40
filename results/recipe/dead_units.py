#!/usr/bin/env python3
"""Dead ReLU units of a run's networks, from its checkpoint (pure Python, no numpy).

    python3 results/recipe/dead_units.py RUN.ckpt.safetensors [SAMPLES]

Feeds SAMPLES (default 32) transitions from the checkpoint's own replay memory (evenly
spaced) through the critic (its input: observation, action, 1) and the actor (observation),
and prints per layer how many units are active on no sample (dead), the mean share of
units active, and the spread of the outputs over the samples. A critic whose Q is the same
for every state (the flat actor's seed 2, README "Hierarchical against flat") shows there.
A critic trained with `train.net.critic_activation = "leaky_relu"` (read from the
checkpoint's config) runs with its leaky units; "dead" then means negative on every sample
(such a unit still passes 1 % of its gradient, so it can come back).
"""
import json
import struct
import sys


def load(path):
    f = open(path, "rb")
    n = struct.unpack("<Q", f.read(8))[0]
    head = json.loads(f.read(n))
    base = 8 + n
    meta = head.pop("__metadata__", {})

    def tensor(name, rows=None):
        h = head[name]
        assert h["dtype"] == "F32", name
        a, b = h["data_offsets"]
        f.seek(base + a)
        if rows is not None:
            # only the rows asked for (the replay memory is large)
            width = h["shape"][1]
            out = []
            for r in rows:
                f.seek(base + a + 4 * width * r)
                out.append(list(struct.unpack(f"<{width}f", f.read(4 * width))))
            return out
        vals = struct.unpack(f"<{(b - a) // 4}f", f.read(b - a))
        shape = h["shape"]
        if len(shape) == 2:
            return [list(vals[i * shape[1]:(i + 1) * shape[1]]) for i in range(shape[0])]
        return list(vals)

    return head, meta, tensor


def layers(head, prefix):
    out, k = [], 0
    while f"{prefix}.{k}.weight" in head:
        out.append(k)
        k += 1
    return out


def run(tensor, head, prefix, xs, last_act, slope=0.0):
    ks = layers(head, prefix)
    report = []
    for k in ks:
        w, b = tensor(f"{prefix}.{k}.weight"), tensor(f"{prefix}.{k}.bias")
        ys = []
        for x in xs:
            ys.append([sum(wi * xi for wi, xi in zip(row, x)) + bi for row, bi in zip(w, b)])
        if k + 1 < len(ks):
            ys = [[v if v > 0 else slope * v for v in y] for y in ys]
            units = len(b)
            alive = [any(y[u] > 0 for y in ys) for u in range(units)]
            share = sum(sum(v > 0 for v in y) for y in ys) / (units * len(ys))
            report.append((f"{prefix}.{k}", units, units - sum(alive), share))
        else:
            ys = [[last_act(v) for v in y] for y in ys]
            vals = [y[0] for y in ys]
            mean = sum(vals) / len(vals)
            sd = (sum((v - mean) ** 2 for v in vals) / len(vals)) ** 0.5
            report.append((f"{prefix}.{k} (output)", len(b), None, (mean, sd, min(vals), max(vals))))
        xs = ys
    return report


def main():
    path = sys.argv[1]
    samples = int(sys.argv[2]) if len(sys.argv) > 2 else 32
    head, meta, tensor = load(path)
    cap = head["replay.obs"]["shape"][0]
    filled = cap
    try:
        filled = min(cap, int(json.loads(json.loads(meta["navtui"])["state"])["replay_len"]))
    except Exception:
        pass
    rows = [i * filled // samples for i in range(samples)]
    obs = tensor("replay.obs", rows)
    act = tensor("replay.act", rows)
    import math
    slope = 0.01 if "leaky_relu" in meta.get("navtui", "") else 0.0
    crit = run(tensor, head, "critic.trunk", [o + a + [1.0] for o, a in zip(obs, act)], lambda v: v, slope)
    actor_prefixes = [p for p in ("actor.trunk",) if f"{p}.0.weight" in head]
    print(f"{path}: {samples} replay transitions" + (" (leaky critic)" if slope else ""))
    for name, units, dead, x in crit:
        if dead is None:
            print(f"  {name}: Q mean {x[0]:.4f} sd {x[1]:.5f} range {x[2]:.4f}..{x[3]:.4f}")
        else:
            print(f"  {name}: {units} units, {dead} dead ({100 * dead / units:.1f} %), {100 * x:.1f} % active on average")
    if "actor.obstacle.0.weight" in head:
        print("  (hierarchical actor: its modules are not examined)")
    else:
        for name, units, dead, x in run(tensor, head, "actor.trunk", obs, math.tanh):
            if dead is None:
                print(f"  {name}: action mean {x[0]:.4f} sd {x[1]:.5f} range {x[2]:.4f}..{x[3]:.4f}")
            else:
                print(f"  {name}: {units} units, {dead} dead ({100 * dead / units:.1f} %), {100 * x:.1f} % active on average")


if __name__ == "__main__":
    main()
