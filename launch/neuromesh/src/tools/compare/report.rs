//! What a comparison shows: its rows, the table printed, compare.md (the
//! same table in Markdown, for docs/results.md) and compare.png (per
//! condition each row's geometric-mean MSE over the joints, drawn as
//! `neuromesh plot` draws: the built-in font, plotters' bitmap).

use std::fmt::Write as _;
use std::path::Path;

use super::conditions::{Condition, CONDITIONS};
use super::runner::{mean_log_mse, Outcome};
use crate::mesh::record::JointResult;

/// One row: a scheme under a condition.
#[derive(Debug, Clone, serde::Serialize)]
pub(super) struct Row {
    pub scheme: String,
    pub condition: String,
    /// Where the gains came from: a launch file, or the PID sweep.
    pub gains_from: String,
    /// PID: each joint's bandwidth, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bandwidth: Option<Vec<f64>>,
    /// The re-tuned PID: the runs its sweep made under this condition.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sweep_runs: Option<usize>,
    /// The run's own files (results.json, timeseries.csv…), relative to the output directory.
    pub run: String,
    /// Why the run stopped before its end (then no figures), if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// The effort rule on every joint, the windowed rule included (false if it stopped).
    pub within_effort_rule: bool,
    /// The effort figures, the worst joint's (after the first second): the
    /// share of ticks saturated, the mean |du| and the worst 0.5 s's mean
    /// |du|, over the limit (none if it stopped).
    pub worst_saturated: Option<f64>,
    pub worst_mean_abs_du: Option<f64>,
    pub worst_window_du: Option<f64>,
    /// The largest over the joints of this row's MSE over the same scheme's nominal MSE.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_vs_nominal: Option<f64>,
    pub joints: Vec<JointResult>,
}

impl Row {
    pub(super) fn new(scheme: &str, condition: &str, gains_from: String, run: String, out: &Outcome) -> Self {
        let joints = out.joints.clone();
        let ran = out.stopped.is_none();
        let worst = |f: fn(&JointResult) -> f64| ran.then(|| joints.iter().map(f).fold(0.0, f64::max));
        Self {
            scheme: scheme.into(),
            condition: condition.into(),
            gains_from,
            bandwidth: None,
            sweep_runs: None,
            run,
            stopped: out.stopped.clone(),
            within_effort_rule: out.inside(),
            worst_saturated: worst(|j| j.saturated_fraction),
            worst_mean_abs_du: worst(|j| j.mean_abs_du),
            worst_window_du: worst(|j| j.worst_window_du),
            worst_vs_nominal: None,
            joints,
        }
    }
}

/// Every row's `worst_vs_nominal`, against its scheme's nominal row.
pub(super) fn against_nominal(rows: &mut [Row]) {
    let nominal: Vec<(String, Vec<f64>)> = rows
        .iter()
        .filter(|r| r.condition == "nominal")
        .map(|r| (r.scheme.clone(), r.joints.iter().map(|j| j.mse).collect()))
        .collect();
    for r in rows.iter_mut().filter(|r| r.stopped.is_none()) {
        if let Some((_, mse)) = nominal.iter().find(|(s, m)| *s == r.scheme && !m.is_empty()) {
            r.worst_vs_nominal = Some(r.joints.iter().zip(mse).map(|(j, m)| j.mse / m).fold(0.0, f64::max));
        }
    }
}

/// compare.json.
#[derive(Debug, serde::Serialize)]
pub(super) struct Comparison {
    pub launch: String,
    pub robot: String,
    pub duration: f64,
    pub period: f64,
    pub conditions: Vec<Condition>,
    /// The schemes compared and where their gains come from.
    pub schemes: Vec<SchemeSource>,
    pub pid_sweep: String,
    /// The bandwidths each PID joint may get, rad/s.
    pub pid_grid: Vec<f64>,
    /// Runs made in all (the PID sweeps' included), and how long it took, s.
    pub runs: usize,
    /// Of them, runs that stopped before their end (PID sweeps' included).
    pub runs_stopped: usize,
    pub seconds: f64,
    pub rows: Vec<Row>,
}

#[derive(Debug, serde::Serialize)]
pub(super) struct SchemeSource {
    pub scheme: String,
    pub gains_from: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay_known_gains_from: Option<String>,
}

fn wn_text(r: &Row) -> String {
    r.bandwidth.as_ref().map_or(String::new(), |w| w.iter().map(|x| format!("{x:.0}")).collect::<Vec<_>>().join("/"))
}

fn pct(x: Option<f64>) -> String {
    x.map_or("-".into(), |x| format!("{:.2}%", 100.0 * x))
}

fn ratio_text(r: &Row) -> String {
    r.worst_vs_nominal.map_or("-".into(), |x| match x {
        x if x < 10.0 => format!("{x:.2}"),
        x if x < 100.0 => format!("{x:.1}"),
        x => format!("{x:.0}"),
    })
}

/// Why a run stopped, in short: the gateway's message up to its first `;`
/// or its state in brackets (the whole message is in compare.json).
fn short(why: &str) -> &str {
    let end = [" (q =", ";", "\n"].iter().filter_map(|p| why.find(p)).min().unwrap_or(why.len());
    &why[..end]
}

/// The table on stdout.
pub(super) fn print_table(c: &Comparison) {
    let n = c.rows.first().map_or(0, |r| r.joints.len());
    let mut head = format!("{:<14} {:<12}", "condition", "scheme");
    for j in 1..=n {
        head += &format!(" {:>10}", format!("MSE j{j}"));
    }
    head += "  x nominal  worst sat  worst |du|  worst 0.5 s  effort rule  wn (rad/s)";
    println!("{head}");
    for r in &c.rows {
        let mut line = format!("{:<14} {:<12}", r.condition, r.scheme);
        if let Some(why) = &r.stopped {
            println!("{line} stopped: {}", short(why));
            continue;
        }
        for j in &r.joints {
            line += &format!(" {:>10.3e}", j.mse);
        }
        line += &format!(
            "  {:>9}  {:>9}  {:>10}  {:>11}  {:<11}  {}",
            ratio_text(r),
            pct(r.worst_saturated),
            pct(r.worst_mean_abs_du),
            pct(r.worst_window_du),
            if r.within_effort_rule { "yes" } else { "NO" },
            wn_text(r)
        );
        println!("{}", line.trim_end());
    }
    println!(
        "(MSE in rad², m² for a prismatic joint; x nominal: the worst joint's MSE over the same row's nominal; effort \
         after the first second, the worst joint's: ≤ 1 % of ticks saturated, mean |du| ≤ 5 % of the limit, and in the \
         worst 0.5 s mean |du| ≤ 10 %; pid: tuned once on the nominal plant, pid_retuned: swept under each condition)"
    );
}

/// The table in Markdown (compare.md).
pub(super) fn markdown(c: &Comparison) -> String {
    let n = c.rows.first().map_or(0, |r| r.joints.len());
    let mut s = String::from("| condition | scheme |");
    for j in 1..=n {
        let _ = write!(s, " MSE j{j} |");
    }
    s += " × nominal | worst saturated / mean \\|Δu\\| / 0.5 s | effort rule |\n|---|---|";
    s += &"---|".repeat(n + 3);
    s.push('\n');
    for r in &c.rows {
        let wn = wn_text(r);
        let scheme = if wn.is_empty() { r.scheme.clone() } else { format!("{} (ωn {wn})", r.scheme) };
        let _ = write!(s, "| {} | {scheme} |", r.condition);
        if let Some(why) = &r.stopped {
            let _ = writeln!(s, " stopped: {} |{}", short(why).replace('|', "/"), " |".repeat(n + 2));
            continue;
        }
        for j in &r.joints {
            let _ = write!(s, " {:.2e} |", j.mse);
        }
        let pct = |x: Option<f64>| x.map_or("-".into(), |x| format!("{:.1} %", 100.0 * x));
        let _ = writeln!(
            s,
            " {} | {} / {} / {} | {} |",
            ratio_text(r),
            pct(r.worst_saturated),
            pct(r.worst_mean_abs_du),
            pct(r.worst_window_du),
            if r.within_effort_rule { "yes" } else { "**no**" }
        );
    }
    s
}

/// compare.png: per condition, each row's geometric-mean MSE over the
/// joints (log scale); a bar outside the effort rule is drawn hollow.
pub(super) fn draw(path: &Path, c: &Comparison) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let mut schemes: Vec<&str> = vec![];
    for r in &c.rows {
        if !schemes.contains(&r.scheme.as_str()) {
            schemes.push(&r.scheme);
        }
    }
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    // A run that stopped: a hollow bar to the top.
    let values: Vec<f64> = c
        .rows
        .iter()
        .map(|r| if r.stopped.is_some() { f64::NAN } else { mean_log_mse(&r.joints) / std::f64::consts::LN_10 })
        .collect();
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = if lo.is_finite() { ((lo - 0.5).floor(), (hi + 0.5).ceil()) } else { (-10.0, 0.0) };
    let values: Vec<f64> = values.into_iter().map(|v| if v.is_finite() { v } else { hi }).collect();
    let root = BitMapBackend::new(path, (1500, 650)).into_drawing_area();
    root.fill(&WHITE)?;
    let groups = CONDITIONS.len();
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: geometric-mean MSE over the joints (hollow: outside the effort rule; to the top: stopped)",
                c.robot
            ),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..groups as f64, lo..hi)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("log10 MSE (rad²)")
        .label_style(("sans-serif", 14))
        .draw()?;
    let width = 0.8 / schemes.len().max(1) as f64;
    let mut labelled = vec![false; schemes.len()];
    for (r, v) in c.rows.iter().zip(&values) {
        let g = CONDITIONS.iter().position(|c| c.name == r.condition).unwrap_or(0) as f64;
        let s = schemes.iter().position(|s| *s == r.scheme).unwrap_or(0);
        let x0 = g + 0.1 + s as f64 * width;
        let style = colours[s % colours.len()];
        let fill = if r.within_effort_rule { style.filled() } else { style.stroke_width(2) };
        let bar = chart.draw_series(std::iter::once(Rectangle::new([(x0, lo), (x0 + width * 0.9, *v)], fill)))?;
        if !std::mem::replace(&mut labelled[s], true) {
            bar.label(r.scheme.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], style.filled()));
        }
    }
    for (g, cond) in CONDITIONS.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(g as f64 + 0.5, lo));
        let label = Text::new(cond.name.to_string(), (x - 4 * cond.name.len() as i32, y + 12), ("sans-serif", 15));
        root.draw(&label)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .border_style(BLACK)
        .background_style(WHITE)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present().map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
