#!/usr/bin/env bash
# The docs/results.md tables: every shipped simulated launch file as a 20 s
# lockstep mesh (`neuromesh run --clock lockstep`), one markdown row per joint,
# then the lockstep speed beside `neuromesh sim`. Effort after the first
# second as in results.json, and the first second's own effort (start-up).
#
#   launch/results_table.sh > /tmp/tables.md
#
# Uses target/release/neuromesh (or $CARGO_TARGET_DIR/release/neuromesh).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${CARGO_TARGET_DIR:-target}/release/neuromesh"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
names=(two_dof two_dof_dnbs two_dof_mixed two_dof_pid pa10_dnbc pa10_dnbs anat_dnbc anat_dnbs)
for f in "${names[@]}"; do
  "$bin" run "launch/$f.toml" --clock lockstep --quiet --out "$out/run-$f" > /dev/null
  "$bin" sim "launch/$f.toml" --out "$out/sim-$f" > "$out/sim-$f.txt"
done
python3 - "$out" "${names[@]}" <<'PY'
import csv, json, re, sys
out, names = sys.argv[1], sys.argv[2:]
print("| launch | joint | scheme | MSE | published | ours / published | max \\|tau\\| / limit | saturated | mean \\|du\\| | first second: saturated / mean \\|du\\| |")
print("|---|---|---|---|---|---|---|---|---|---|")
for f in names:
    d = f"{out}/run-{f}"
    rows = list(csv.DictReader(open(f"{d}/timeseries.csv")))
    for r in json.load(open(f"{d}/results.json")):
        j, lim = r["joint"], r["torque_limit"]
        us = [float(x[f"u{j}"]) for x in rows if float(x["t"]) < 1.0]
        sat = sum(abs(u) >= lim * (1 - 1e-9) for u in us) / len(us)
        du = sum(abs(a - b) for a, b in zip(us[1:], us)) / (len(us) - 1) / lim
        print(f"| {f} | {j} | {r['scheme']} | {r['mse']:.4e} | {r['published_mse']:.4e} | {r['mse'] / r['published_mse']:.1e} "
              f"| {r['max_abs_torque']:.2f} / {lim:g} | {100 * r['saturated_fraction']:.2f} % | {100 * r['mean_abs_du']:.2f} % "
              f"| {100 * sat:.0f} % / {100 * du:.1f} % |")
print()
print("| launch | joints | mesh ticks/s | in-process ticks/s | mesh round trip p50 / p99 (µs) |")
print("|---|---|---|---|---|")
for f in names:
    run = json.load(open(f"{out}/run-{f}/run.json"))
    sim = float(re.search(r"([0-9]+) ticks/s", open(f"{out}/sim-{f}.txt").read()).group(1))
    rt = run.get("round_trip_us", {})
    n = len(json.load(open(f"{out}/run-{f}/results.json")))
    print(f"| {f} | {n} | {run['ticks_per_second']:,.0f} | {sim:,.0f} | {rt.get('p50', float('nan')):.0f} / {rt.get('p99', float('nan')):.0f} |")
PY
