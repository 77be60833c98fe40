#!/usr/bin/env bash
set -u
cd /work/runs/precision

for s in 1 2 3; do
  if [ ! -f bf16-seed$s.eval.json ]; then
    taskset -c 0 /work/bin/navtui-bf16 train --no-ui --experiment 4 --seed $s --episodes 2000 --precision bf16 \
      --set train.ddpg.actor_lr=3e-5 --set train.select_every=250 --out bf16-seed$s > bf16-seed$s.log 2>&1
    taskset -c 0 /work/bin/navtui-bf16 eval --no-ui --map all --seed 0 --policy bf16-seed$s.safetensors --json > bf16-seed$s.eval.json 2>> bf16-seed$s.log
  fi
done
