#!/usr/bin/env bash
# Worker: ./queue5.sh CORE WAIT_PATTERN. Claims each line of queue5.txt
# (CLAIM OUTDIR BIN ARGS...) with mkdir and runs `BIN reproduce --no-ui --out OUTDIR ARGS`
# on CORE. Runs of one variant share OUTDIR; `reproduce --collect` tabulates them.
set -f
cd /work/runs/screen
core=$1
while pgrep -f "$2" >/dev/null; do sleep 15; done
while true; do
  line=""
  while read -r c rest; do
    case "$c" in ''|'#'*) continue;; esac
    if mkdir "claim-$c" 2>/dev/null; then line="$c $rest"; break; fi
  done < queue5.txt
  [ -z "$line" ] && break
  set -- $line; c=$1; out=$2; bin=$3; shift 3
  taskset -c $core $bin reproduce --no-ui --out $out --jobs 1 "$@" > $c.log 2>&1
  touch $c.done
done
