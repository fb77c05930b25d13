#!/usr/bin/env bash
# Measure the expected figures every system test checks its runs against
# (MSE within 3x either way, identifier MSE and effort within 2x) and write
# tests/expected.toml.
#
#   launch/expected_figures.sh            # every lockstep file; [anat_serial] kept as it is
#   launch/expected_figures.sh --serial   # and the serial ANAT re-measured (one realtime run;
#                                         # its mse_max, the worst of many runs, is kept)
#
# Lockstep launch files run under `neuromesh sim` (a lockstep mesh computes
# the same bits: tests/system_robots.rs); the serial ANAT runs as a realtime
# mesh against the virtual device, the way its system test runs it. Uses
# target/release/neuromesh (or $CARGO_TARGET_DIR/release/neuromesh): build it
# first with `cargo build --release -p neuromesh`.
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${CARGO_TARGET_DIR:-target}/release/neuromesh"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
runs=()
for f in two_dof two_dof_dnbs two_dof_mixed two_dof_pid two_dof_waypoints pa10_dnbc pa10_dnbs anat_dnbc anat_dnbs \
         ur5_dnbc panda_dnbc panda_dnbs; do
  "$bin" sim "launch/$f.toml" --out "$out/$f" > /dev/null
  runs+=("$f|neuromesh sim launch/$f.toml --out DIR")
done
if [ "${1:-}" = "--serial" ]; then
  "$bin" run launch/anat_serial.toml --quiet --out "$out/anat_serial" > /dev/null
  runs+=("anat_serial|neuromesh run launch/anat_serial.toml --out DIR (realtime, virtual device)")
fi
cp tests/expected.toml "$out/old.toml"
python3 - "$out" "${runs[@]}" > tests/expected.toml <<'PY'
import datetime, json, re, sys
out, runs = sys.argv[1], sys.argv[2:]
old = open(f"{out}/old.toml").read()
# The serial ANAT's block as it was: hand-kept figures of many realtime runs.
serial = re.search(r"\n\[anat_serial\]\n.*?(?=\n\[|\Z)", old, re.S)
print("# Expected figures per launch file and joint, measured by launch/expected_figures.sh.")
print("# Every system test checks its run's MSE within 3x of these, both ways (a sudden")
print("# 10x improvement is a change to explain too), the identifier's MSE and the effort")
print("# within 2x (tests/support/mod.rs, check_complete_run), and the SPEC §8 effort rule.")
print("# Effort figures are after the first second. Re-measure with the script when a")
print("# change is meant to move them, and say why in the commit.")
print(f'measured = "{datetime.date.today().isoformat()}"')
for r in runs:
    name, command = r.split("|", 1)
    res = json.load(open(f"{out}/{name}/results.json"))
    fmt = lambda key, f: "[" + ", ".join(f.format(j[key]) for j in res) + "]"
    print(f"\n[{name}]")
    print(f'command = "{command}"')
    print(f"mse = {fmt('mse', '{:.4e}')}")
    # DNBC's identifier against the measured position (nan: the joint's scheme has none).
    print("ident_mse = [" + ", ".join("nan" if j["ident_mse"] is None else f"{j['ident_mse']:.4e}" for j in res) + "]")
    print(f"saturated = {fmt('saturated_fraction', '{:.4e}')}")
    print(f"mean_du = {fmt('mean_abs_du', '{:.4e}')}")
    print(f"max_abs_torque = {fmt('max_abs_torque', '{:.2f}')}")
    if name == "anat_serial" and serial:
        kept = re.search(r"^mse_max = .*$", serial.group(0), re.M)
        if kept:
            print(kept.group(0))
if serial and not any(r.startswith("anat_serial|") for r in runs):
    print(serial.group(0).rstrip())
PY
echo "wrote tests/expected.toml"
