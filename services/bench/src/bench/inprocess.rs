//! The one-process bound: the same launch file in one process
//! (`neuromesh sim`), its throughput and the per-step compute of the plant
//! and of each scheme.

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context};

use super::case::Case;
use super::mesh::{neuromesh, run_json};

/// Per-step compute of one launch file's plant and controllers, ns
/// (`neuromesh sim --time-steps`), as cases with the figures in µs.
pub(super) fn step_compute(out: &Path, launch: &str, n: usize, period: f64, secs: f64) -> anyhow::Result<Vec<Case>> {
    let stem = Path::new(launch).file_stem().map_or("x".into(), |s| s.to_string_lossy().to_string());
    let dir = out.join(format!("steps-{stem}"));
    let o = Command::new(neuromesh()?)
        .args(["sim", launch, "--time-steps", "--duration", &secs.to_string(), "--out"])
        .arg(&dir)
        .output()
        .context("cannot run sim")?;
    if !o.status.success() {
        bail!("sim {launch}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let text = std::fs::read_to_string(dir.join("step_ns.json"))
        .with_context(|| format!("no step_ns.json in {}", dir.display()))?;
    let t: serde_json::Value = serde_json::from_str(&text)?;
    let case = |what: String, q: &serde_json::Value| Case {
        p50_us: q["p50"].as_f64().map(|v| v / 1e3),
        p99_us: q["p99"].as_f64().map(|v| v / 1e3),
        ..Case::new(what, "inprocess", n, "lockstep", period, "idle", "-")
    };
    let mut cases = vec![case(format!("plant step ({stem})"), &t["plant"])];
    // Joints of one scheme are pooled by their median: one line per scheme and robot.
    for c in t["controllers"].as_array().into_iter().flatten() {
        cases.push(case(format!("{} step, joint {} ({stem})", c["scheme"].as_str().unwrap_or("?"), c["joint"]), c));
    }
    Ok(cases)
}

/// The same launch file in one process and one thread: the compute lower bound.
pub(super) fn in_process(out: &Path, launch: &str, n: usize, period: f64) -> anyhow::Result<Case> {
    let dir = out.join(format!("inprocess-{n}"));
    let o = Command::new(neuromesh()?).args(["sim", launch, "--out"]).arg(&dir).output().context("cannot run sim")?;
    if !o.status.success() {
        bail!("sim {launch}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let run = run_json(&dir)?;
    Ok(Case {
        ticks_per_s: run["ticks_per_second"].as_f64(),
        ..Case::new(format!("throughput {n} joints"), "inprocess", n, "lockstep", period, "idle", "-")
    })
}
