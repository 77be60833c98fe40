"""Checks the README's PyTorch loader against navtui: replays an eval trace through the actor.

    pip install torch safetensors
    navtui eval --no-ui --map env3 --episodes 20 --policy NAME --trace t.jsonl
    python3 tests/pytorch_actor.py policies/NAME.safetensors t.jsonl

The loader below is the README's, verbatim. Not run by CI (no torch there).
"""
import torch, torch.nn as nn
from safetensors.torch import load_file

def mlp(sizes, last):
    layers = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers += [nn.Linear(a, b), nn.ReLU() if i < len(sizes) - 2 else last]
    return nn.Sequential(*layers)

class Actor(nn.Module):                      # the hierarchical actor, Fig. 2
    def __init__(self):
        super().__init__()
        self.obstacle = mlp([21, 300, 150], nn.ReLU())
        self.goal = mlp([3, 200, 150], nn.ReLU())
        self.trunk = mlp([300, 300, 400, 300, 200, 200, 1], nn.Tanh())
    def forward(self, obs):                  # obs: (batch, 23), layout v1
        o = self.obstacle(torch.cat([obs[:, :20], obs[:, 22:23]], 1))
        g = self.goal(obs[:, 20:23])
        return self.trunk(torch.cat([o, g], 1))

def load(path):                              # nn.Sequential numbers modules 0, 2, 4, ...
    actor = Actor()
    sd = {}
    for k, v in load_file(path).items():
        mod, i, p = k.removeprefix("actor.").rsplit(".", 2)
        sd[f"{mod}.{2 * int(i)}.{p}"] = v
    actor.load_state_dict(sd)
    return actor


import json, sys
actor = load(sys.argv[1])
worst, n, prev = 0.0, 0, None
with torch.no_grad():
    for line in open(sys.argv[2]):
        r = json.loads(line)
        if r["type"] == "step":
            a = actor(torch.tensor([prev]))[0, 0].item()
            worst = max(worst, abs(a - r["action"])); n += 1
        prev = r["obs"]
print(f"{n} actions, max |torch - navtui| = {worst:.2e}")
sys.exit(0 if n > 0 and worst < 1e-4 else 1)
