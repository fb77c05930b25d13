//! `neuromesh compare`: a launch file's robot and reference under every
//! scheme (DNBC, DNBS, PID) and every condition a real arm adds (nominal,
//! one period of delay, motor lag, encoder noise, a payload, the inertia
//! guessed ×2), each run in this process (`neuromesh sim`'s speed). One
//! table, compare.json, compare.png, and every run's own results under
//! `runs/` (docs/pid.md has the conditions and the PID sweep).

use std::path::{Path, PathBuf};

use anyhow::Context;
use nm_config::{Launch, PidSection, Scheme};

use super::sim::run_in_process;
use crate::mesh::record::JointResult;

/// Arguments of `neuromesh compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// The launch file whose robot, reference and plant are compared
    /// (simulated plants only). The gains of the schemes it does not run
    /// come from the launch files beside it for the same robot and reference.
    pub launch: PathBuf,
    /// Directory for compare.json, compare.png and runs/ (default: compare/<launch name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the launch file's duration, s (a quick look; the figures then compare less).
    #[arg(long)]
    pub duration: Option<f64>,
    /// A TrueType font for the figure's labels (default: the built-in DejaVu Sans).
    #[arg(long)]
    pub font: Option<PathBuf>,
}

/// The conditions, in table order: a name, and what it does to a launch file.
const CONDITIONS: [(&str, &str); 7] = [
    ("nominal", "the launch file as it is"),
    ("delay", "[plant] delay_ticks = 1: every command acts one period late; the controllers are not told"),
    ("delay_known", "the same delay, and every DNBC and DNBS joint told delay_ticks = 1, with the gains of a launch file tuned for the delay where one is beside it (PID: as delay)"),
    ("motor_lag", "[plant] motor_lag = T: a first-order torque lag of one period"),
    ("encoder_noise", "[plant] encoder_noise = 2: white noise of 2 counts RMS on every encoder"),
    ("payload", "[plant] payload = the last link's mass: the last link carries twice its mass"),
    ("inertia_x2", "every controller told twice its inertia (the plant unchanged)"),
];

/// The PID bandwidths swept, rad/s: 5 · √2^i up to wn T = 0.75.
fn pid_bandwidths(period: f64) -> Vec<f64> {
    (0..40).map(|i| 5.0 * 2f64.sqrt().powi(i)).take_while(|wn| wn * period <= 0.75).collect()
}

/// The SPEC §8 effort rule on every joint (after the first second), and
/// the windowed rule: the worst 0.5 s at most 10 % mean |du| (a run too
/// short for a whole window has none to fail).
fn within_effort_rule(joints: &[JointResult]) -> bool {
    joints.iter().all(|j| j.saturated_fraction <= 0.01 && j.mean_abs_du <= 0.05 && !(j.worst_window_du > 0.10))
}

/// Geometric mean of the joints' MSE: what the PID sweep minimizes.
fn mean_log_mse(joints: &[JointResult]) -> f64 {
    joints.iter().map(|j| j.mse.max(1e-300).ln()).sum::<f64>() / joints.len() as f64
}

/// Apply a condition to a launch file.
fn condition(launch: &Launch, name: &str) -> anyhow::Result<Launch> {
    let mut l = launch.clone();
    match name {
        "nominal" => {}
        "delay" => l.plant.delay_ticks = 1,
        "delay_known" => {
            l.plant.delay_ticks = 1;
            for j in &mut l.joint {
                if let Some(d) = &mut j.dnbc {
                    d.delay_ticks = 1;
                }
                if let Some(d) = &mut j.dnbs {
                    d.delay_ticks = 1;
                }
            }
        }
        "motor_lag" => l.plant.motor_lag = l.run.period,
        "encoder_noise" => l.plant.encoder_noise = 2.0,
        "payload" => l.plant.payload = l.robot().link.last().map_or(0.0, |link| link.mass),
        "inertia_x2" => l.scale_inertia(2.0).map_err(anyhow::Error::msg)?,
        other => anyhow::bail!("unknown condition {other}"),
    }
    Ok(l)
}

/// Joint j's rough inertia and plausibility box, from whichever section it has.
fn joint_inertia(launch: &Launch, j: usize) -> Option<(f64, f64, f64)> {
    let js = &launch.joint[j];
    js.dnbc
        .map(|d| (d.inertia, d.max_abs_q, d.max_abs_dq))
        .or(js.dnbs.map(|d| (d.inertia, d.max_abs_q, d.max_abs_dq)))
        .or(js.pid.map(|d| (d.inertia, d.max_abs_q, d.max_abs_dq)))
}

/// The launch file with every joint on PID at bandwidth `wn`, damping 1,
/// on the joint's own rough inertia.
fn with_pid(launch: &Launch, wn: f64) -> anyhow::Result<Launch> {
    let mut l = launch.clone();
    for j in 0..l.joint.len() {
        let (inertia, max_abs_q, max_abs_dq) = joint_inertia(launch, j)
            .with_context(|| format!("joint {}: no gains section to take its inertia from", j + 1))?;
        let js = &mut l.joint[j];
        js.scheme = Scheme::Pid;
        js.pid = Some(PidSection {
            inertia,
            bandwidth: Some(wn),
            damping: Some(1.0),
            kp: None,
            ki: None,
            kd: None,
            feedforward: false,
            max_abs_q,
            max_abs_dq,
        });
    }
    Ok(l)
}

/// The launch file with every joint on `scheme`, its gains from `source`.
fn with_scheme(launch: &Launch, source: &Launch, scheme: Scheme) -> Launch {
    let mut l = launch.clone();
    for (js, src) in l.joint.iter_mut().zip(&source.joint) {
        js.scheme = scheme;
        js.dnbc = src.dnbc;
        js.dnbs = src.dnbs;
        js.u0 = src.u0;
    }
    l
}

/// Whether every joint of `l` runs `scheme` and, with `delay`, is told of one
/// period of delay on a plant that has it (a launch file tuned for the
/// delay, e.g. launch/anat_dnbc_delay.toml); without, on a plant without delay.
fn runs_all(l: &Launch, scheme: Scheme, delay: bool) -> bool {
    let told = |j: &nm_config::JointSection| match scheme {
        Scheme::Dnbc => j.dnbc.is_some_and(|d| d.delay_ticks == 1),
        Scheme::Dnbs => j.dnbs.is_some_and(|d| d.delay_ticks == 1),
        Scheme::Pid => false,
    };
    l.plant.delay_ticks == u32::from(delay) && l.joint.iter().all(|j| j.scheme == scheme && (!delay || told(j)))
}

/// Where `scheme`'s gains come from: the launch file itself if every joint
/// runs it, else the first launch file beside it (by name) for the same
/// robot, reference and number of joints whose every joint runs it. With
/// `delay`: only a file tuned for one period of delay ([`runs_all`]).
fn gains_source(
    args: &CompareArgs,
    launch: &Launch,
    scheme: Scheme,
    delay: bool,
) -> anyhow::Result<Option<(PathBuf, Launch)>> {
    if runs_all(launch, scheme, delay) {
        return Ok(Some((args.launch.clone(), launch.clone())));
    }
    let dir = args.launch.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    for path in files {
        let Ok(other) = nm_runtime::load_launch(&path) else { continue };
        let same = other.robot().name == launch.robot().name
            && other.reference == launch.reference
            && other.joint.len() == launch.joint.len()
            && other.plant.backend == nm_config::Backend::Sim;
        if same && runs_all(&other, scheme, delay) {
            return Ok(Some((path, other)));
        }
    }
    Ok(None)
}

/// One row of the comparison.
#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    scheme: String,
    condition: String,
    /// The launch file the gains came from.
    gains_from: String,
    /// PID: the bandwidth the sweep chose, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    bandwidth: Option<f64>,
    within_effort_rule: bool,
    joints: Vec<JointResult>,
}

#[derive(Debug, serde::Serialize)]
struct Comparison {
    launch: String,
    robot: String,
    duration: f64,
    period: f64,
    conditions: Vec<Condition>,
    pid_sweep: String,
    rows: Vec<Row>,
}

#[derive(Debug, serde::Serialize)]
struct Condition {
    name: String,
    meaning: String,
}

/// PID under one condition: the bandwidth of the sweep with the lowest
/// geometric-mean MSE among those inside the effort rule on every joint
/// (none inside: the lowest bandwidth, flagged).
fn pid_row(base: &Launch, cond: &str, out: &Path) -> anyhow::Result<Row> {
    // Each bandwidth's run goes to its own directory; the chosen one is kept
    // as runs/pid-<condition> (its series too), the others are removed.
    let sweep = out.join("runs").join(format!("pid-{cond}-sweep"));
    let mut runs: Vec<(f64, PathBuf, Vec<JointResult>)> = vec![];
    for (i, wn) in pid_bandwidths(base.run.period).into_iter().enumerate() {
        let dir = sweep.join(i.to_string());
        let (joints, _) = run_in_process(&condition(&with_pid(base, wn)?, cond)?, &dir, false)?;
        runs.push((wn, dir, joints));
    }
    let inside = runs
        .iter()
        .filter(|(.., j)| within_effort_rule(j))
        .min_by(|a, b| mean_log_mse(&a.2).total_cmp(&mean_log_mse(&b.2)));
    let (wn, dir, joints) = inside.or(runs.first()).context("no PID bandwidth to sweep at this period")?.clone();
    let kept = out.join("runs").join(format!("pid-{cond}"));
    let _ = std::fs::remove_dir_all(&kept);
    std::fs::rename(&dir, &kept).with_context(|| format!("cannot move {} to {}", dir.display(), kept.display()))?;
    let _ = std::fs::remove_dir_all(&sweep);
    Ok(Row {
        scheme: "pid".into(),
        condition: cond.into(),
        gains_from: format!("bandwidth sweep on the launch file's inertias (wn = {wn:.1} rad/s)"),
        bandwidth: Some(wn),
        within_effort_rule: within_effort_rule(&joints),
        joints,
    })
}

fn print_table(c: &Comparison) {
    let n = c.rows.first().map_or(0, |r| r.joints.len());
    let mut head = format!("{:<14} {:<6}", "condition", "scheme");
    for j in 1..=n {
        head += &format!(" {:>10}", format!("MSE j{j}"));
    }
    head += "  worst sat  worst |du|  worst 0.5 s  effort rule";
    println!("{head}");
    for r in &c.rows {
        let mut line = format!("{:<14} {:<6}", r.condition, r.scheme);
        for j in &r.joints {
            line += &format!(" {:>10.3e}", j.mse);
        }
        let sat = r.joints.iter().map(|j| j.saturated_fraction).fold(0.0, f64::max);
        let du = r.joints.iter().map(|j| j.mean_abs_du).fold(0.0, f64::max);
        let window = r.joints.iter().map(|j| j.worst_window_du).fold(0.0, f64::max);
        line += &format!(
            "  {:>8.2}%  {:>9.2}%  {:>10.2}%  {}",
            100.0 * sat,
            100.0 * du,
            100.0 * window,
            if r.within_effort_rule { "yes" } else { "NO" }
        );
        if let Some(wn) = r.bandwidth {
            line += &format!("  (wn {wn:.0})");
        }
        println!("{line}");
    }
    println!(
        "(MSE in rad², m² for a prismatic joint; effort after the first second: ≤ 1 % of ticks saturated, mean |du| ≤ 5 % \
         of the limit, and in the worst 0.5 s mean |du| ≤ 10 %)"
    );
}

pub fn compare(args: &CompareArgs) -> anyhow::Result<()> {
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(d) = args.duration {
        launch.run.duration = d;
    }
    launch.validate(&args.launch.display().to_string())?;
    anyhow::ensure!(
        launch.plant.backend == nm_config::Backend::Sim,
        "{}: compare runs the simulated plant only (this file drives the ANAT over its serial link)",
        args.launch.display()
    );
    let stem = args.launch.file_stem().map_or("launch".into(), |s| s.to_string_lossy().into_owned());
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("compare").join(&stem));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut rows = vec![];
    let mut sources = vec![];
    for scheme in [Scheme::Dnbc, Scheme::Dnbs] {
        match gains_source(args, &launch, scheme, false)? {
            Some((path, source)) => {
                // Told of the delay, a scheme runs the gains tuned for it where a launch file has them.
                let delay =
                    gains_source(args, &launch, scheme, true)?.map(|(p, s)| (p, with_scheme(&launch, &s, scheme)));
                sources.push((scheme, path, with_scheme(&launch, &source, scheme), delay))
            }
            None => eprintln!(
                "neuromesh compare: no launch file beside {} runs {} on every joint of this robot: {} left out",
                args.launch.display(),
                scheme.name(),
                scheme.name()
            ),
        }
    }
    for (cond, _) in CONDITIONS {
        for (scheme, path, l, delay) in &sources {
            let (path, l) = match delay {
                Some((p, d)) if cond == "delay_known" => (p, d),
                _ => (path, l),
            };
            let l = condition(l, cond)?;
            let dir = out.join("runs").join(format!("{}-{cond}", scheme.name()));
            let (joints, _) = run_in_process(&l, &dir, false)?;
            rows.push(Row {
                scheme: scheme.name().into(),
                condition: cond.into(),
                gains_from: path.display().to_string(),
                bandwidth: None,
                within_effort_rule: within_effort_rule(&joints),
                joints,
            });
        }
        rows.push(pid_row(&launch, cond, &out)?);
        eprintln!("neuromesh compare: {cond} done");
    }
    let c = Comparison {
        launch: args.launch.display().to_string(),
        robot: launch.robot().name.clone(),
        duration: launch.run.duration,
        period: launch.run.period,
        conditions: CONDITIONS.iter().map(|(n, m)| Condition { name: n.to_string(), meaning: m.to_string() }).collect(),
        pid_sweep: "per condition, wn = 5·√2^i rad/s up to wn T = 0.75 (damping 1, kp = m wn², kd = 2 m wn, ki = m wn³/10 on each joint's rough inertia); the wn with the lowest geometric-mean MSE over the joints among those inside the effort rule on every joint"
            .to_string(),
        rows,
    };
    print_table(&c);
    let json = out.join("compare.json");
    std::fs::write(&json, serde_json::to_string_pretty(&c)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;
    let png = out.join("compare.png");
    super::plot::load_font(args.font.as_deref())?;
    draw(&png, &c)?;
    println!("compare: {} and {}", json.display(), png.display());
    Ok(())
}

/// compare.png: per condition, each scheme's geometric-mean MSE over the
/// joints (log scale); a bar outside the effort rule is drawn hollow.
fn draw(path: &Path, c: &Comparison) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let mut schemes: Vec<String> = c.rows.iter().map(|r| r.scheme.clone()).collect();
    schemes.sort();
    schemes.dedup();
    let colours = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44)];
    let values: Vec<f64> = c.rows.iter().map(|r| mean_log_mse(&r.joints) / std::f64::consts::LN_10).collect();
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = ((lo - 0.5).floor(), (hi + 0.5).ceil());
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let groups = CONDITIONS.len();
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: geometric-mean MSE over the joints (hollow: outside the effort rule)", c.robot),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..groups as f64, lo..hi)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("log10 MSE (rad²)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let width = 0.8 / schemes.len().max(1) as f64;
    let mut labelled = vec![false; schemes.len()];
    for (r, v) in c.rows.iter().zip(&values) {
        let g = CONDITIONS.iter().position(|(n, _)| *n == r.condition).unwrap_or(0) as f64;
        let s = schemes.iter().position(|s| *s == r.scheme).unwrap_or(0);
        let x0 = g + 0.1 + s as f64 * width;
        let style = colours[s % colours.len()];
        let fill = if r.within_effort_rule { style.filled() } else { style.stroke_width(2) };
        let bar = chart
            .draw_series(std::iter::once(Rectangle::new([(x0, lo), (x0 + width * 0.9, *v)], fill)))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if !std::mem::replace(&mut labelled[s], true) {
            bar.label(r.scheme.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], style.filled()));
        }
    }
    for (g, (name, _)) in CONDITIONS.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(g as f64 + 0.5, lo));
        let label = Text::new(name.to_string(), (x - 4 * name.len() as i32, y + 12), ("sans-serif", 15));
        root.draw(&label).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
