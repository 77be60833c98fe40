#!/usr/bin/env bash
# Worker: ./queue3.sh CORE [WAIT_PATTERN]. Claims each line of queue3.txt
# (CLAIM OUTDIR SEEDS BIN --set...) with mkdir and runs it on CORE as an exp-4 screen run
# of 2000 episodes. Runs of one variant share OUTDIR; `reproduce --collect` tabulates them.
cd /work/runs/screen
core=$1
[ -n "${2:-}" ] && while pgrep -f "$2" >/dev/null; do sleep 20; done
BASE="--experiments 4 --episodes 2000 --jobs 1 --set train.precision=bf16 --set train.ddpg.actor_lr=3e-5 --set train.select_every=250"
while true; do
  line=""
  while read -r c rest; do
    case "$c" in ''|'#'*) continue;; esac
    if mkdir "claim-$c" 2>/dev/null; then line="$c $rest"; break; fi
  done < queue3.txt
  [ -z "$line" ] && break
  set -- $line; c=$1; out=$2; seeds=$3; bin=$4; shift 4
  taskset -c $core $bin reproduce --no-ui --out $out --seeds $seeds $BASE "$@" > $c.log 2>&1
  touch $c.done
done
