#!/usr/bin/env bash
# End-to-end check of the interactive session as a person would do it: the release binary
# under tmux at 120 x 40; keys 2, space, ., ?, Esc, q; the pane captured after each and checked;
# the process must exit with 0; then live training, and the session ended by SIGTERM and by its
# terminal closing. Run by .ci/run after `cargo test --release`.
set -euo pipefail
cd "$(dirname "$0")/.."
# The binary `cargo test --release` built, wherever CARGO_TARGET_DIR puts it (relative to
# the workspace, as cargo reads it); built only if that run has not.
TARGET="${CARGO_TARGET_DIR:-target}"
case "$TARGET" in /*) ;; *) TARGET="$PWD/$TARGET" ;; esac
BIN="$TARGET/release/navtui"
[ -x "$BIN" ] || cargo build --release --bin navtui
[ -x "$BIN" ] || { echo "tui smoke: no binary at $BIN"; exit 1; }
command -v tmux >/dev/null || { echo "tui smoke: tmux is not installed"; exit 1; }

S="navtui-smoke-$$"
OUT="$(mktemp -d)"
cleanup() {
  tmux kill-session -t "$S" 2>/dev/null || true
  tmux kill-session -t "$S-keep" 2>/dev/null || true
  rm -rf "$OUT"
}
trap cleanup EXIT
# A session that outlives the checks' own: tmux's server exits with its last session, and a
# new-session right after a kill-session can reach it exiting ("server exited unexpectedly").
tmux new-session -d -s "$S-keep" "sleep 3600"
passed=0
failed=0

pass() { echo "ok: $1"; passed=$((passed + 1)); }
fail() { echo "FAILED: $1"; failed=$((failed + 1)); }

# status_after FILE: waits up to 5 s for FILE to be written, then prints the status the
# session's shell saved in $OUT/exit (or "none").
status_after() {
  for _ in $(seq 1 50); do [ -s "$1" ] && break; sleep 0.1; done
  cat "$OUT/exit" 2>/dev/null || echo none
}

capture() { tmux capture-pane -p -t "$S" > "$OUT/pane" 2>/dev/null || true; }

# wait_for LABEL PATTERN: waits up to 5 s for PATTERN (grep -E) on the pane.
wait_for() {
  for _ in $(seq 1 50); do
    capture
    if grep -Eq -- "$2" "$OUT/pane"; then
      pass "$1"
      return 0
    fi
    sleep 0.1
  done
  fail "$1 (no /$2/ on screen):"
  cat "$OUT/pane"
  return 1
}

tmux new-session -d -s "$S" -x 120 -y 40 "cd '$PWD' && '$BIN' --controller apf; echo \$? > '$OUT/exit'; sleep 5"
wait_for "session opens on Env-1" "map +Env-1"

tmux send-keys -t "$S" 2
wait_for "key 2 switches to Env-2" "map +Env-2"

tmux send-keys -t "$S" Space
wait_for "space pauses" "eval +paused"
capture
# One step on from where it paused: the next step of the episode, or, when the pause caught an
# episode at its last step (the first Env-2 episode ends at step 2, 0.2 s at 1x: a loaded
# machine pauses there), the first step of the next.
read -r ep st < <(grep -Eo "episode +[0-9]+ +step [0-9]+" "$OUT/pane" | head -1 | awk '{print $2, $4}')
tmux send-keys -t "$S" .
wait_for "'.' advances one step" "episode +$ep +step $((st + 1))\b|episode +$((ep + 1)) +step 1\b"

tmux send-keys -t "$S" '?'
wait_for "? shows the help" "show or hide this help"

# Esc closes the help without quitting: the legend is back and the session still runs.
tmux send-keys -t "$S" Escape
sleep 0.5
wait_for "Esc closes the help, the session runs on" "q:quit"
capture
if [ -s "$OUT/exit" ] || grep -q "show or hide this help" "$OUT/pane"; then
  fail "Esc in the help quit the session or left the help open"
fi

tmux send-keys -t "$S" q
code=$(status_after "$OUT/exit")
if [ "$code" = 0 ]; then
  pass "q quits with exit code 0"
else
  fail "exit code $code"
fi

# Live training is the headless run: a 6-episode curriculum (3 on Env-1, then 3 on Env-2) at
# speed max reaches the second stage and ends by itself.
tmux kill-session -t "$S" 2>/dev/null || true
rm -f "$OUT/exit"
tmux new-session -d -s "$S" -x 120 -y 40 "cd '$OUT' && '$BIN' train --experiment 4 --episodes 6 --set train.ddpg.actor_lr=3e-5 --out live; echo \$? > '$OUT/exit'; sleep 30"
wait_for "live training opens on stage 1, Env-1" "stage +1/2 Env-1"
tmux send-keys -t "$S" + + + +
for _ in $(seq 1 60); do capture; grep -q "training done" "$OUT/pane" && break; sleep 1; done
if grep -q "stage +2/2 Env-2" "$OUT/pane" || grep -q "2/2 Env-2" "$OUT/pane"; then
  pass "live training reaches the Env-2 stage"
else
  fail "live training never showed stage 2/2 Env-2:"; cat "$OUT/pane"
fi
wait_for "live training ends with 'training done'" "training done"
wait_for "the live run wrote its log" "episode 6/6"
if [ "$(($(wc -l < "$OUT/live.csv") - 1))" = 6 ]; then
  pass "live.csv holds the 6 episodes"
else
  fail "live.csv: $(wc -l < "$OUT/live.csv" 2>/dev/null) lines"
fi
tmux send-keys -t "$S" q

# A signal ends the session as q does: SIGTERM puts the terminal back (canonical mode again)
# and the status names it (143); a terminal that closes (SIGHUP) takes the session with it.
tmux kill-session -t "$S" 2>/dev/null || true
rm -f "$OUT/exit"
tmux new-session -d -s "$S" -x 120 -y 40 "cd '$PWD' && '$BIN' --controller apf; echo \$? > '$OUT/exit'; stty -a > '$OUT/stty'; sleep 30"
wait_for "a session to signal opens" "map +Env-1"
pid=$(pgrep -P "$(tmux display -p -t "$S" '#{pane_pid}')" -x navtui || true)
kill -TERM "$pid" 2>/dev/null || true
code=$(status_after "$OUT/stty")
if [ "$code" = 143 ] && grep -Eq '(^| )icanon' "$OUT/stty"; then
  pass "SIGTERM quits with 143 and the terminal restored"
else
  fail "after SIGTERM, exit code $code, terminal: $(grep -Eo -- '-?icanon' "$OUT/stty" 2>/dev/null)"
fi
tmux kill-session -t "$S" 2>/dev/null || true
tmux new-session -d -s "$S" -x 120 -y 40 "cd '$PWD' && exec '$BIN' --controller apf"
wait_for "a session to close opens" "map +Env-1"
pid=$(tmux display -p -t "$S" '#{pane_pid}')
tmux kill-session -t "$S"
for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$pid" 2>/dev/null; then
  fail "the session outlived its terminal (pid $pid)"
  kill -KILL "$pid" 2>/dev/null || true
else
  pass "the session ends with its terminal"
fi

# A terminal that closes with its SIGHUP ignored (nohup), the session paused: crossterm's
# reader would spin on the dead terminal forever; the session ends, saying why, with 1.
rm -f "$OUT/exit" "$OUT/err"
tmux new-session -d -s "$S" -x 120 -y 40 "cd '$PWD' && sh -c \"trap '' HUP; '$BIN' --controller apf 2>'$OUT/err'; echo \\\$? > '$OUT/exit'\""
wait_for "a session under nohup opens" "map +Env-1"
tmux send-keys -t "$S" Space
wait_for "it pauses" "eval +paused"
pid=$(pgrep -P "$(pgrep -P "$(tmux display -p -t "$S" '#{pane_pid}')" -x sh || echo 0)" -x navtui || true)
tmux kill-session -t "$S"
code=$(status_after "$OUT/exit")
if [ "$code" = 1 ] && grep -q "the terminal hung up" "$OUT/err"; then
  pass "a hung-up terminal ends a session that ignores SIGHUP"
else
  fail "after the terminal closed under nohup: exit $code, stderr: $(cat "$OUT/err" 2>/dev/null)"
  [ -n "$pid" ] && kill -KILL "$pid" 2>/dev/null || true
fi

echo "tui smoke: $passed passed, $failed failed"
[ "$failed" = 0 ]
