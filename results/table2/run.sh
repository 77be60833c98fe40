#!/usr/bin/env bash
# Issue 8 study: experiments 1-3 x seeds 1-3 (exp 4 reused from results/precision bf16 runs,
# same flags). Each worker claims a run with mkdir; resumes if a checkpoint exists.
set -u
cd /work/runs/repro
BIN=/work/bin/navtui-s6
FLAGS="--episodes 2000 --set train.precision=bf16 --set train.ddpg.actor_lr=3e-5 --set train.select_every=250"
for e in 1 2 3; do for s in 1 2 3; do
  r=exp$e-seed$s
  mkdir claim-$r 2>/dev/null || continue
  if [ ! -f $r.eval.json ]; then
    if [ -f $r.ckpt.safetensors ]; then
      $BIN train --no-ui --resume $r.ckpt.safetensors >> $r.log 2>&1
    else
      $BIN train --no-ui --experiment $e --seed $s $FLAGS --out $r > $r.log 2>&1
    fi
    $BIN eval --no-ui --map all --seed 0 --policy $r.safetensors --json > $r.eval.json.tmp 2>> $r.log && mv $r.eval.json.tmp $r.eval.json
    $BIN eval --no-ui --map all --seed 0 --policy $r.last.safetensors --json > $r.last.eval.json.tmp 2>> $r.log && mv $r.last.eval.json.tmp $r.last.eval.json
  fi
done; done
