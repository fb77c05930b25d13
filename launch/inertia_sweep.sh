#!/usr/bin/env bash
# The issue-15 robustness table: every shipped launch file (simulated plants)
# under `neuromesh sim` with every joint's a-priori inertia scaled, the plant
# unchanged. Per joint: MSE / the ×1 MSE, % of ticks saturated, mean |Δu| as
# a % of the limit (effort after the first second).
#
#   launch/inertia_sweep.sh [SCALE ...]        (default: 0.5 1 2)
#
# Uses target/release/neuromesh (or $CARGO_TARGET_DIR/release/neuromesh).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${CARGO_TARGET_DIR:-target}/release/neuromesh"
scales=("${@:-0.5 1 2}")
[ $# -eq 0 ] && scales=(0.5 1 2)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for f in two_dof two_dof_dnbs pa10_dnbc pa10_dnbs anat_dnbc anat_dnbs; do
  for s in 1 "${scales[@]}"; do
    "$bin" sim "launch/$f.toml" --inertia-scale "$s" --out "$out/$f-$s" > /dev/null
  done
  for s in "${scales[@]}"; do
    python3 - "$f" "$s" "$out/$f-1/results.json" "$out/$f-$s/results.json" <<'PY'
import json, sys
f, s, base, run = sys.argv[1], sys.argv[2], *map(lambda p: json.load(open(p)), sys.argv[3:5])
for b, j in zip(base, run):
    print(f"{f}\t×{s}\tj{j['joint']}\t{j['mse']:.2e}\t×{j['mse'] / b['mse']:.2f}"
          f"\t{100 * j['saturated_fraction']:.1f}%\t{100 * j['mean_abs_du']:.1f}%")
PY
  done
done | column -t -N launch,inertia,joint,MSE,ratio,saturated,mean_du
