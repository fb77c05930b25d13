#!/usr/bin/env bash
# Demo: the PA10-7CE in realtime (1 kHz, 7 joint-controller processes); at
# t = 5 s joint 3's controller is SIGKILLed (as a crash would), the gateway
# holds joint 3 on its gravity fallback within one tick, the supervisor
# restarts the controller, which resumes from its snapshot and gets the joint
# back bumplessly; at t = 10 s joint 3 is restarted on purpose. Watch the
# event log and the status tables.
#
#   launch/demo_kill_restart.sh [launch-file] [out-dir]
#
# Needs a built neuromesh (cargo build --release -p neuromesh), or set NEUROMESH.
set -euo pipefail
cd "$(dirname "$0")/.."
launch="${1:-launch/pa10_dnbc.toml}"
out="${2:-results/demo_kill_restart}"
bin="${NEUROMESH:-target/release/neuromesh}"
[ -x "$bin" ] || { echo "no $bin: run cargo build --release -p neuromesh first (or set NEUROMESH)" >&2; exit 2; }
mesh="demo-$$"
mkdir -p "$out"

"$bin" run "$launch" --out "$out" --clock realtime --duration 20 --mesh "$mesh" --quiet > "$out/demo.log" 2>&1 &
launcher=$!
trap 'kill -INT $launcher 2>/dev/null || true; wait $launcher 2>/dev/null || true' EXIT

until grep -q '^running:' "$out/demo.log" 2>/dev/null; do
  kill -0 $launcher 2>/dev/null || { cat "$out/demo.log"; exit 1; }
  sleep 0.1
done
echo "mesh $mesh is running ($launch, realtime)"
"$bin" ctl --mesh "$mesh" status

sleep 5
echo; echo "== t = 5 s: SIGKILL joint 3's controller"
"$bin" ctl --mesh "$mesh" kill 3
sleep 1
"$bin" ctl --mesh "$mesh" status

sleep 4
echo; echo "== t = 10 s: restart joint 3's controller on purpose"
"$bin" ctl --mesh "$mesh" restart 3
sleep 1
"$bin" ctl --mesh "$mesh" status

wait $launcher
trap - EXIT
echo; echo "== what happened (events.log)"
grep -E 'joint 3|ctl' "$out/events.log" || true
echo; echo "== results"
sed -n '/^joint  scheme/,$p' "$out/demo.log"
