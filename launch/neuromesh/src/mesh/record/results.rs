//! The files and figures of a run: `results.json` (a line per joint),
//! `run.json` (the mesh as a whole), how they are written, and the table
//! printed at the end.

use std::path::Path;

use anyhow::Context;
use nm_runtime::Histogram;
use serde::Serialize;

/// One joint's line of `results.json`.
#[derive(Debug, Clone, Serialize)]
pub struct JointResult {
    pub joint: usize,
    pub scheme: String,
    pub mse: f64,
    pub published_mse: Option<f64>,
    /// The identifier's own MSE: its estimate chi1 against the measured
    /// position, over the ticks it ran (null for a scheme without an identifier).
    pub ident_mse: Option<f64>,
    /// The largest trace of the EKF covariance P and the largest weight-vector
    /// norm over the run (null for a scheme without an EKF).
    pub max_trace_p: Option<f64>,
    pub max_weight_norm: Option<f64>,
    /// DNBC: the fraction of the ticks under the controller on which the
    /// law's equivalent control was inside its bound, |u| < u0 (the first
    /// branch of the dissertation's (3.31); on the others it applies u0 in
    /// its direction), the whole run, start-up included (null for other
    /// schemes). Not the sliding mode's reaching condition, which is about
    /// the surface (|S(k+1)| < |S(k)| outside the quasi-sliding band); it
    /// was called `reaching_held` before 2026-12-20, wrongly.
    pub below_bound_fraction: Option<f64>,
    pub max_abs_torque: f64,
    pub torque_limit: f64,
    pub deadline_misses: u32,
    /// Hardware link: replies from this joint's card that were bad and not used.
    pub bad_replies: u32,
    /// Ticks the controller rejected its measurement (implausible or not
    /// finite) and held its output, and ticks it had no reference window for.
    pub measurements_rejected: u64,
    pub no_reference: u64,
    /// Ticks the joint was under its fallback or in the hand-over back to its controller.
    pub fallback_ticks: u64,
    /// Times the supervisor started this joint's controller again.
    pub restarts: u32,
    pub saturated_fraction: f64,
    pub mean_abs_du: f64,
    /// The windowed effort rule: the worst 0.5 s after the first second,
    /// its mean |du| over the limit, and when it starts (s).
    pub worst_window_du: f64,
    pub worst_window_at: f64,
    pub rms_torque: f64,
    pub ticks: u64,
    /// Range of the joint's true position over the run, and whether it stayed
    /// inside the robot file's position limits.
    pub q_min: f64,
    pub q_max: f64,
    pub within_position_limits: bool,
}

/// `run.json`: the mesh as a whole.
#[derive(Debug, Serialize)]
pub struct RunResult {
    pub mesh: String,
    pub robot: String,
    /// "sim" (the simulated plant) or "anat" (the serial link).
    pub plant: &'static str,
    pub clock: String,
    pub period: f64,
    pub duration: f64,
    pub ticks_expected: u64,
    pub ticks_received: u64,
    pub lost_samples: u64,
    pub complete: bool,
    pub wall_seconds: f64,
    pub ticks_per_second: f64,
    pub round_trip_us: Option<Latency>,
    /// Ticks whose round trip (all commands in) took longer than the realtime
    /// deadline, though the gateway still found every command when it looked
    /// (it was late itself); not deadline misses, but overruns.
    pub round_trips_over_deadline: u64,
    /// Realtime: the ticks on which some joint missed its deadline, by cause.
    pub miss_causes: MissCauses,
    /// Realtime: the ticks whose wait for commands ran to the deadline, and
    /// how long past it the gateway stopped waiting (its timer's lateness;
    /// a gateway that waited for a silent controller would show it here).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waits_to_deadline: Option<DeadlineWaits>,
    /// Lockstep: ticks whose commands the gateway found at its once-a-period
    /// look because the answer count stayed short (a controller died between
    /// publishing and counting), and the longest such tick's round trip, µs.
    pub found_by_timed_look: TimedLooks,
    /// A plant with its own clock (an outside plant in realtime): ticks
    /// whose reading came more than one plant period after the one before
    /// (the plant ran periods on held torques). 0 for every other plant.
    pub plant_periods_skipped: u64,
    pub mse_of: &'static str,
    /// A mesh across hosts (docs/distributed.md): each joint's host.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hosts: Option<Vec<String>>,
    /// A mesh across hosts: per remote joint, the round trip through the
    /// bridges (its state out of this host to its command back), µs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remote_round_trip_us: Option<serde_json::Value>,
    /// A mesh across hosts: per remote joint, the commands that arrived from
    /// its host (its host's `host.json` has how many were sent, `commands_out`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remote_commands_in: Option<serde_json::Value>,
}

/// Deadline misses by cause. A tick is the gateway's when it published the
/// states later than half the deadline after the tick's due time (its own
/// timer wake-up or read was late, leaving the controllers too little time);
/// otherwise a controller was late: woken late, preempted or slow.
#[derive(Debug, Default, Serialize)]
pub struct MissCauses {
    pub ticks_with_misses: u64,
    pub gateway_published_late: u64,
    pub controller_late: u64,
    /// The first ticks with misses (at most 50): which joints, how late the gateway published.
    pub first: Vec<MissRecord>,
}

/// See [`RunResult::waits_to_deadline`].
#[derive(Debug, Serialize)]
pub struct DeadlineWaits {
    pub ticks: u64,
    pub past_deadline_us: Latency,
}

/// See [`RunResult::found_by_timed_look`].
#[derive(Debug, Default, Serialize)]
pub struct TimedLooks {
    pub ticks: u64,
    pub longest_round_trip_us: f64,
}

#[derive(Debug, Serialize)]
pub struct MissRecord {
    pub tick: u64,
    pub joints: Vec<usize>,
    pub gateway_published_late_us: f64,
}

#[derive(Debug, Serialize)]
pub struct Latency {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub samples: u64,
}

impl Latency {
    /// A histogram's quantiles, µs (None if it is empty).
    pub(super) fn of(h: &Histogram) -> Option<Self> {
        h.quantile_us(0.5).map(|p50| Latency {
            p50,
            p99: h.quantile_us(0.99).unwrap_or(f64::NAN),
            p999: h.quantile_us(0.999).unwrap_or(f64::NAN),
            max: h.max_us(),
            samples: h.count(),
        })
    }
}

/// Write results.json and run.json into `out`.
pub fn write_results(out: &Path, joints: &[JointResult], run: &RunResult) -> anyhow::Result<()> {
    for (name, body) in
        [("results.json", serde_json::to_string_pretty(joints)?), ("run.json", serde_json::to_string_pretty(run)?)]
    {
        let path = out.join(name);
        std::fs::write(&path, body + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The table printed at the end of a run.
pub fn table(joints: &[JointResult], run: &RunResult) -> String {
    let serial = run.plant == "anat";
    let mut s = String::from(
        "joint  scheme  MSE          published     ratio    max|tau| / limit    saturated  mean|du|  worst 0.5 s  misses  in limits",
    );
    s += if serial { "  bad replies\n" } else { "\n" };
    for j in joints {
        let published = j.published_mse.map_or("-".to_string(), |p| format!("{p:.4e}"));
        let ratio = j.published_mse.map_or("-".to_string(), |p| format!("{:.1e}", j.mse / p));
        s += &format!(
            "{:>5}  {:<6}  {:<11.4e}  {:<12}  {:>6}  {:>8.2} / {:<8.1}  {:>8.2}%  {:>7.2}%  {:>10.2}%  {:>6}  {}",
            j.joint,
            j.scheme,
            j.mse,
            published,
            ratio,
            j.max_abs_torque,
            j.torque_limit,
            100.0 * j.saturated_fraction,
            100.0 * j.mean_abs_du,
            100.0 * j.worst_window_du,
            j.deadline_misses,
            if j.within_position_limits { "yes" } else { "NO " }
        );
        s += &if serial { format!("  {:>17}\n", j.bad_replies) } else { "\n".to_string() };
    }
    s += "(MSE in rad², m² for a prismatic joint; ratio = ours / published; effort figures after the first second;\n \
          worst 0.5 s: the mean|du| of the run's worst half second)\n";
    s += &format!(
        "{} of {} ticks, {} clock, {:.0} ticks/s",
        run.ticks_received, run.ticks_expected, run.clock, run.ticks_per_second
    );
    if let Some(l) = &run.round_trip_us {
        s += &format!(", round trip p50 {:.0} µs p99 {:.0} µs max {:.0} µs", l.p50, l.p99, l.max);
    }
    if run.lost_samples > 0 {
        s +=
            &format!("\nWARNING: {} plant samples were lost by the launcher: figures are incomplete", run.lost_samples);
    }
    s
}
