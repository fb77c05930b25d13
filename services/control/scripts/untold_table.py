#!/usr/bin/env python3
"""The untold-robustness table (issue 29; docs/dnbc.md, docs/dnbs.md "Untold: delay, lag and noise").

Runs each launch file under `neuromesh sim` on the nominal plant and under
each condition (its [plant] keys added, the controllers told nothing), and
prints per joint: MSE ratio to the file's own nominal, saturated %, mean |du| %
and worst 0.5 s window %, with PASS/FAIL against the rule (<= 1 %, <= 5 %,
<= 10 %, ratio <= 10).

  services/control/scripts/untold_table.py [--bin PATH] [--only COND,...] [--set KEY=VAL ...] FILE...

--set adds `KEY = VAL` to every [joint.dnbc]/[joint.dnbs] section (a
controller key to try without editing the file). Needs the release binary
($CARGO_TARGET_DIR/release/neuromesh).
"""
import argparse, json, os, re, subprocess, sys, tempfile

CONDITIONS = {
    "nominal": {},
    "delay": {"delay_ticks": "1"},
    "motor_lag": {"motor_lag": "T"},
    "encoder_noise": {"encoder_noise": "2"},
    "friction_x2": {"friction_scale": "2"},
    "ripple": {"torque_ripple": "0.02"},
}
CONDITIONS["real_arm"] = {k: v for c in list(CONDITIONS.values()) for k, v in c.items()}


def variant(text, keys, period, sets):
    keys = {k: (repr(period) if v == "T" else v) for k, v in keys.items()}
    lines = "".join(f"{k} = {v}\n" for k, v in keys.items())
    for s in sets:
        key = s.split("=", 1)[0].strip()
        if re.search(rf"^{re.escape(key)}\s*=", text, re.M):
            text = re.sub(rf"^{re.escape(key)}\s*=.*$", s, text, flags=re.M)
        else:
            text = re.sub(r"^(\[joint\.(dnbc|dnbs)\]\n)", lambda m: m.group(1) + s + "\n", text, flags=re.M)
    if not keys:
        return text
    if re.search(r"^\[plant\]\s*$", text, re.M):
        return re.sub(r"^\[plant\]\s*\n", "[plant]\n" + lines, text, count=1, flags=re.M)
    return text + "\n[plant]\n" + lines


def run(bin_, launch_dir, name, text, out):
    path = os.path.join(launch_dir, f".untold_{os.getpid()}_{name}.toml")
    open(path, "w").write(text)
    try:
        r = subprocess.run([bin_, "sim", path, "--out", out], capture_output=True, text=True)
        if r.returncode != 0:
            return None, r.stderr.strip().splitlines()[-1] if r.stderr else "failed"
        return json.load(open(os.path.join(out, "results.json"))), None
    finally:
        os.unlink(path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release/neuromesh"))
    ap.add_argument("--only", default=",".join(CONDITIONS))
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--json", help="write all figures here")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    conds = a.only.split(",")
    if "nominal" not in conds:
        conds = ["nominal"] + conds
    tmp = tempfile.mkdtemp()
    everything = {}
    worst_all = True
    for f in a.files:
        text = open(f).read()
        period = float(re.search(r"^period\s*=\s*([0-9.eE+-]+)", text, re.M).group(1))
        base = None
        everything[f] = {}
        for c in conds:
            res, err = run(a.bin, os.path.dirname(os.path.abspath(f)), c, variant(text, CONDITIONS[c], period, a.set),
                           os.path.join(tmp, os.path.basename(f) + "." + c))
            if res is None:
                print(f"{os.path.basename(f):18} {c:14} ERROR {err}")
                worst_all = False
                continue
            if c == "nominal":
                base = res
            everything[f][c] = res
            cells, ok = [], True
            for j, r in enumerate(res):
                ratio = r["mse"] / base[j]["mse"]
                pub = r.get("published_mse")
                sat, du, win = 100 * r["saturated_fraction"], 100 * r["mean_abs_du"], 100 * r["worst_window_du"]
                jok = sat <= 1 and du <= 5 and win <= 10 and (ratio <= 10 if c != "nominal" else True)
                if c == "nominal" and pub is not None and r["mse"] > pub:
                    jok = False
                ok &= jok
                cells.append(f"{'' if jok else '*'}{ratio:.2g}|{sat:.1f}|{du:.1f}|{win:.1f}"
                             if c != "nominal" else f"{'' if jok else '*'}{r['mse']:.2e}|{sat:.1f}|{du:.1f}|{win:.1f}")
            worst_all &= ok
            print(f"{os.path.basename(f):18} {c:14} {'ok  ' if ok else 'FAIL'} " + "  ".join(cells), flush=True)
    if a.json:
        json.dump(everything, open(a.json, "w"), indent=1)
    print("ALL OK" if worst_all else "NOT ALL OK")


main()
