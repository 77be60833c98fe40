#!/bin/bash
# Once a base run's episode-2400 stage checkpoint exists: stop the base run (TERM) and fork
# it with two shadow actors.
cd /work/runs/s31
started=""
while true; do
  for S in 1 2 3; do
    case " $started " in *" $S "*) continue;; esac
    if [ -e base/exp5-seed$S.ep2400.ckpt.safetensors ]; then
      pid=$(pgrep -f "out base/exp5-seed$S " | head -1)
      [ -n "$pid" ] && kill -TERM $pid
      sleep 5
      setsid nohup /work/bin/navtui-31b train --no-ui --fork base/exp5-seed$S.ep2400.ckpt.safetensors --out shadow2/exp5-seed$S --set train.shadow_actors=2 > shadow2/log$S.txt 2>&1 < /dev/null &
      echo "$(date +%T) seed $S: base stopped, fork started"
      started="$started $S"
    fi
  done
  [ $(echo $started | wc -w) = 3 ] && exit 0
  sleep 15
done
