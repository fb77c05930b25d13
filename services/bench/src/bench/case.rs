//! One measured case of performance.json ([`Case`]): its figures, repeated
//! runs of one case reduced to the median run, the context switches counted
//! around a case, and performance.json written with its table.

use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use nm_runtime::Histogram;

/// One measured case of performance.json.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub case: String,
    pub transport: &'static str,
    pub joints: usize,
    pub mode: &'static str,
    pub period_us: f64,
    pub load: &'static str,
    pub p50_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub p999_us: Option<f64>,
    pub max_us: Option<f64>,
    pub ticks_per_s: Option<f64>,
    pub deadline_misses: Option<u64>,
    /// The scheduling knobs of the case (`Knobs::name`).
    pub knobs: &'static str,
    /// Voluntary context switches (a process going to sleep to be woken
    /// again) per tick, over every process of the case.
    pub wakeups_per_tick: Option<f64>,
    /// Involuntary context switches (preemptions) per tick, over every process.
    pub preemptions_per_tick: Option<f64>,
    /// Lockstep: the throughput of every run of the case, ascending (the
    /// case's figures are the median run's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ticks_per_s_runs: Vec<f64>,
    /// Realtime, a robot at its own period, idle: the round-trip p50 of
    /// every run of the case, ascending (the case's figures are the run of
    /// median p50).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub p50_us_runs: Vec<f64>,
}

impl Case {
    /// A case with no figures yet.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        case: String,
        transport: &'static str,
        joints: usize,
        mode: &'static str,
        period: f64,
        load: &'static str,
        knobs: &'static str,
    ) -> Self {
        Self {
            case,
            transport,
            joints,
            mode,
            period_us: period * 1e6,
            load,
            p50_us: None,
            p99_us: None,
            p999_us: None,
            max_us: None,
            ticks_per_s: None,
            deadline_misses: None,
            knobs,
            wakeups_per_tick: None,
            preemptions_per_tick: None,
            ticks_per_s_runs: Vec::new(),
            p50_us_runs: Vec::new(),
        }
    }

    /// The round-trip quantiles of `h` (none if it is empty).
    pub(super) fn with_latency(mut self, h: &Histogram) -> Self {
        (self.p50_us, self.p99_us, self.p999_us) = (h.quantile_us(0.5), h.quantile_us(0.99), h.quantile_us(0.999));
        self.max_us = self.p50_us.map(|_| h.max_us());
        self
    }
}

/// Of repeated runs of one case, the run of median `key`, and every run's
/// `key` ascending.
fn median_by(mut runs: Vec<Case>, key: fn(&Case) -> Option<f64>) -> (Case, Vec<f64>) {
    runs.sort_by(|a, b| key(a).unwrap_or(0.0).total_cmp(&key(b).unwrap_or(0.0)));
    let all: Vec<f64> = runs.iter().filter_map(key).collect();
    (runs.swap_remove(runs.len() / 2), all)
}

/// `rounds` rounds of `round` (one run of each transport of a case, in
/// turn), as each transport's runs.
pub(super) fn in_turns(
    rounds: usize,
    mut round: impl FnMut() -> anyhow::Result<Vec<Case>>,
) -> anyhow::Result<Vec<Vec<Case>>> {
    let mut runs: Vec<Vec<Case>> = Vec::new();
    for _ in 0..rounds {
        let cases = round()?;
        runs.resize_with(cases.len(), Vec::new);
        for (i, c) in cases.into_iter().enumerate() {
            runs[i].push(c);
        }
    }
    Ok(runs)
}

/// Of repeated lockstep runs, the run of median throughput, with every
/// run's throughput beside it (`ticks_per_s_runs`).
pub(super) fn median_run(runs: Vec<Case>) -> Case {
    let (median, all) = median_by(runs, |c| c.ticks_per_s);
    Case { ticks_per_s_runs: all, ..median }
}

/// Of repeated realtime runs, the run of median p50, with every run's p50
/// beside it (`p50_us_runs`; none for a single run).
pub(super) fn median_latency_run(runs: Vec<Case>) -> Case {
    let repeated = runs.len() > 1;
    let (median, all) = median_by(runs, |c| c.p50_us);
    Case { p50_us_runs: if repeated { all } else { Vec::new() }, ..median }
}

/// Context switches of this process and its waited-for descendants so far:
/// (voluntary, involuntary).
fn context_switches() -> (u64, u64) {
    let mut total = (0, 0);
    for of in [nm_runtime::UsageOf::This, nm_runtime::UsageOf::Children] {
        let (voluntary, involuntary) = nm_runtime::context_switches(of);
        total.0 += voluntary;
        total.1 += involuntary;
    }
    total
}

/// Measure one case: the case's own figures, plus its context switches per tick.
pub(super) fn counted(
    ticks: impl FnOnce(&Case) -> f64,
    f: impl FnOnce() -> anyhow::Result<Case>,
) -> anyhow::Result<Case> {
    let before = context_switches();
    let mut c = f()?;
    let after = context_switches();
    let t = ticks(&c);
    if t > 0.0 {
        c.wakeups_per_tick = Some((after.0 - before.0) as f64 / t);
        c.preemptions_per_tick = Some((after.1 - before.1) as f64 / t);
    }
    Ok(c)
}

/// Write performance.json and print the table.
pub(super) fn finish(out: &Path, cases: &[Case]) -> anyhow::Result<()> {
    let path = out.join("performance.json");
    std::fs::write(&path, serde_json::to_string_pretty(cases)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    print_table(cases);
    println!("written: {}", path.display());
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(v) if v.abs() < 10.0 => format!("{v:.2}"),
        Some(v) => format!("{v:.0}"),
    }
}

fn print_table(cases: &[Case]) {
    println!("| case | transport | knobs | joints | mode | period µs | load | p50 µs | p99 µs | p99.9 µs | max µs | ticks/s | misses | wake-ups/tick | preempt./tick |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for c in cases {
        println!(
            "| {} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.case,
            c.transport,
            c.knobs,
            c.joints,
            c.mode,
            c.period_us,
            c.load,
            opt(c.p50_us),
            opt(c.p99_us),
            opt(c.p999_us),
            opt(c.max_us),
            opt(c.ticks_per_s),
            c.deadline_misses.map_or("-".into(), |m| m.to_string()),
            opt(c.wakeups_per_tick),
            opt(c.preemptions_per_tick)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(p50: f64, ticks_per_s: f64) -> Case {
        let c = Case::new("round trip".into(), "uds", 7, "realtime", 1e-3, "idle", "default");
        Case { p50_us: Some(p50), p99_us: Some(2.0 * p50), ticks_per_s: Some(ticks_per_s), ..c }
    }

    #[test]
    fn a_repeated_case_keeps_its_median_run_whole_with_every_run_beside_it() {
        let c = median_latency_run(vec![run(130.0, 1.0), run(95.0, 2.0), run(110.0, 3.0)]);
        // The figures are one run's, not a mix of quantiles from different runs.
        assert_eq!((c.p50_us, c.p99_us, c.ticks_per_s), (Some(110.0), Some(220.0), Some(3.0)));
        assert_eq!(c.p50_us_runs, [95.0, 110.0, 130.0]);
        assert!(c.ticks_per_s_runs.is_empty());
        let c =
            median_run(vec![run(1.0, 7000.0), run(2.0, 7400.0), run(3.0, 6900.0), run(4.0, 7100.0), run(5.0, 7300.0)]);
        assert_eq!((c.ticks_per_s, c.p50_us), (Some(7100.0), Some(4.0)));
        assert_eq!(c.ticks_per_s_runs, [6900.0, 7000.0, 7100.0, 7300.0, 7400.0]);
    }

    #[test]
    fn rounds_in_turns_come_back_as_each_transports_runs_in_order() {
        let mut k = 0.0;
        let runs = in_turns(3, || {
            k += 1.0;
            Ok(vec![run(k, 0.0), run(10.0 * k, 0.0)])
        })
        .unwrap();
        let p50s: Vec<Vec<f64>> = runs.iter().map(|r| r.iter().filter_map(|c| c.p50_us).collect()).collect();
        assert_eq!(p50s, [vec![1.0, 2.0, 3.0], vec![10.0, 20.0, 30.0]]);
    }

    #[test]
    fn a_single_run_lists_no_runs() {
        let c = median_latency_run(vec![run(100.0, 1.0)]);
        assert_eq!(c.p50_us, Some(100.0));
        assert!(c.p50_us_runs.is_empty(), "{:?}", c.p50_us_runs);
    }
}
