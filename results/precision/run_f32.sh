#!/usr/bin/env bash
set -u
cd /work/runs/precision
for s in 1 2 3; do
  if [ ! -f f32-seed$s.eval.json ]; then
    taskset -c 1 /work/bin/navtui-base train --no-ui --experiment 4 --seed $s --episodes 2000 \
      --set train.ddpg.actor_lr=3e-5 --set train.select_every=250 --out f32-seed$s > f32-seed$s.log 2>&1
    taskset -c 1 /work/bin/navtui-base eval --no-ui --map all --seed 0 --policy f32-seed$s.safetensors --json > f32-seed$s.eval.json 2>> f32-seed$s.log
  fi
done
