#!/usr/bin/env bash
# Worker: ./queue.sh QUEUE_FILE CORE. Claims each line of QUEUE_FILE (CLAIM OUTDIR BIN ARGS...)
# with mkdir and runs `BIN reproduce --no-ui --out OUTDIR --jobs 1 ARGS` pinned to CORE, in
# /work/runs/screen. Runs of one variant share OUTDIR; `reproduce --collect` tabulates them.
# (queue3.sh and queue4.sh are the same loop with the file name fixed: records of sessions 7-8.)
set -f
cd /work/runs/screen
queue=$1 core=$2
while true; do
  line=""
  while read -r c rest; do
    case "$c" in ''|'#'*) continue;; esac
    if mkdir "claim-$c" 2>/dev/null; then line="$c $rest"; break; fi
  done < "$queue"
  [ -z "$line" ] && break
  set -- $line; c=$1; out=$2; bin=$3; shift 3
  taskset -c "$core" "$bin" reproduce --no-ui --out "$out" --jobs 1 "$@" > "$c.log" 2>&1
  touch "$c.done"
done
