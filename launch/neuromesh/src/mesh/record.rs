//! What the launcher makes of `plant/state`: the per-joint figures, the time
//! series, the round-trip latencies, and the files of a run.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use ipc_types::{joint_mode, PlantState};
use nm_config::{published_mse, Launch};
use nm_control::metrics::JointMetrics;
use nm_runtime::Histogram;
use nm_trajectory::Trajectory;

mod results;
pub use results::*;

/// Accumulates a run tick by tick in bounded memory (the CSV streams to disk).
pub struct Recorder {
    /// The reference as followed: the launch file's, then each motion command.
    trajectory: Trajectory,
    limits: Vec<nm_trajectory::Limits>,
    period: f64,
    n: usize,
    metrics: Vec<JointMetrics>,
    misses: Vec<u32>,
    fallback_ticks: Vec<u64>,
    q_range: Vec<(f64, f64)>,
    csv: std::io::BufWriter<std::fs::File>,
    pub received: u64,
    pub lost: u64,
    next_tick: u64,
    latency: Histogram,
    deadline_ns: u64,
    over_deadline: u64,
    causes: MissCauses,
    /// Realtime: how long past the deadline each wait that ran to it ended.
    past_deadline: Histogram,
    timed_looks: TimedLooks,
    plant_skipped: u64,
    bad_replies: Vec<u32>,
    first_ns: Option<u64>,
    last_ns: u64,
    /// The plant measures motor currents (the serial ANAT): timeseries.csv gets `i1..in`.
    currents: bool,
    /// Per joint: sum of the identifier's squared error x1 − chi1 and its samples.
    ident: Vec<(f64, u64)>,
    /// Per joint: the largest trace of P and weight norm reported (NaN: none).
    ekf_max: Vec<(f64, f64)>,
    /// Per joint: the bound u0, and (ticks under the controller, those with |u| < u0).
    below_bound: Vec<(f64, u64, u64)>,
    /// The controllers' statuses: counts, and runs as they begin and end.
    pub statuses: super::status::Statuses,
    /// The last accepted motion command's progress (`ctl move --wait`): its
    /// ticks, each joint's latest position and path error since it started.
    motion: ipc_types::MotionProgress,
}

impl Recorder {
    pub fn new(launch: &Launch, trajectory: Trajectory, out: &Path) -> anyhow::Result<Self> {
        let n = launch.joint.len();
        let path = out.join("timeseries.csv");
        let file = std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut csv = std::io::BufWriter::new(file);
        let mut header = String::from("t");
        for j in 1..=n {
            header += &format!(",q{j},qd{j},chi{j},u{j},mode{j}");
        }
        let currents = launch.plant.backend == nm_config::Backend::Anat;
        if currents {
            // After every joint's block, so readers of the per-joint columns are unchanged.
            for j in 1..=n {
                header += &format!(",i{j}");
            }
        }
        // Last, per joint: 1 if its command missed this tick's deadline.
        for j in 1..=n {
            header += &format!(",miss{j}");
        }
        // A hardware link, after those: 1 if the joint's reply this tick was
        // bad (its reading held, STALE to the controller).
        if currents {
            for j in 1..=n {
                header += &format!(",bad{j}");
            }
        }
        writeln!(csv, "{header}")?;
        Ok(Self {
            trajectory,
            limits: launch.limits(),
            period: launch.run.period,
            n,
            metrics: launch.robot().effort_limits().into_iter().map(|limit| JointMetrics::new(limit, 1.0)).collect(),
            misses: vec![0; n],
            fallback_ticks: vec![0; n],
            q_range: vec![(f64::INFINITY, f64::NEG_INFINITY); n],
            csv,
            received: 0,
            lost: 0,
            next_tick: 0,
            latency: Histogram::new(),
            deadline_ns: (launch.run.deadline * launch.run.period * 1e9) as u64,
            over_deadline: 0,
            causes: MissCauses::default(),
            past_deadline: Histogram::new(),
            timed_looks: TimedLooks::default(),
            plant_skipped: 0,
            bad_replies: vec![0; n],
            first_ns: None,
            last_ns: 0,
            currents,
            ident: vec![(0.0, 0); n],
            ekf_max: vec![(f64::NAN, f64::NAN); n],
            below_bound: (0..n).map(|j| (launch.u0(j), 0, 0)).collect(),
            statuses: super::status::Statuses::new(n),
            motion: ipc_types::MotionProgress { joints: n as u32, ..ipc_types::MotionProgress::NONE },
        })
    }

    /// Take one plant sample received at wall time `now_ns`.
    pub fn add(&mut self, s: &PlantState, now_ns: u64) -> anyhow::Result<()> {
        if s.tick != self.next_tick {
            self.lost += s.tick.saturating_sub(self.next_tick);
        }
        self.next_tick = s.tick + 1;
        self.received += 1;
        self.first_ns.get_or_insert(now_ns);
        self.last_ns = now_ns;
        if s.round_trip_ns > 0 && s.mode[..self.n].iter().all(|&m| m == joint_mode::CONTROLLER) {
            self.latency.add(s.round_trip_ns);
            self.over_deadline += u64::from(s.round_trip_ns > self.deadline_ns);
        }
        if s.wait_past_deadline_ns > 0 {
            self.past_deadline.add(s.wait_past_deadline_ns);
        }
        self.plant_skipped += u64::from(s.flags & ipc_types::state_flags::PLANT_SKIPPED != 0);
        if s.flags & ipc_types::state_flags::FOUND_BY_TIMED_LOOK != 0 {
            let t = &mut self.timed_looks;
            t.ticks += 1;
            t.longest_round_trip_us = t.longest_round_trip_us.max(s.round_trip_ns as f64 / 1e3);
        }
        let missed = |j: &usize| s.misses[*j] > self.misses[*j];
        let mut missed_now = [false; ipc_types::MAX_JOINTS];
        for (j, m) in missed_now.iter_mut().enumerate().take(self.n) {
            *m = missed(&j);
        }
        if (0..self.n).any(|j| missed(&j)) {
            let joints = (self.causes.first.len() < 50).then(|| (0..self.n).filter(missed).map(|j| j + 1).collect());
            let c = &mut self.causes;
            c.ticks_with_misses += 1;
            if s.publish_late_ns > self.deadline_ns / 2 {
                c.gateway_published_late += 1;
            } else {
                c.controller_late += 1;
            }
            if let Some(joints) = joints {
                c.first.push(MissRecord {
                    tick: s.tick,
                    joints,
                    gateway_published_late_us: s.publish_late_ns as f64 / 1e3,
                });
            }
        }
        let mut bad_now = [false; ipc_types::MAX_JOINTS];
        for (j, b) in bad_now.iter_mut().enumerate().take(self.n) {
            *b = s.bad_replies[j] > self.bad_replies[j];
        }
        self.bad_replies.copy_from_slice(&s.bad_replies[..self.n]);
        self.statuses.add(s.tick, &s.status[..self.n]);
        write!(self.csv, "{}", s.time)?;
        for j in 0..self.n {
            let qd = self.trajectory.position(j, s.time).unwrap_or(f64::NAN);
            self.metrics[j].add(s.time, s.q[j] - qd, s.u[j]);
            self.motion.q[j] = s.q[j];
            if self.motion.end_tick > 0 && s.tick >= self.motion.start_tick {
                // f64::max keeps the other operand when one is NaN.
                self.motion.path_error[j] = self.motion.path_error[j].max((s.q[j] - qd).abs());
            }
            self.misses[j] = s.misses[j];
            self.fallback_ticks[j] += u64::from(s.mode[j] != joint_mode::CONTROLLER);
            let r = &mut self.q_range[j];
            *r = (r.0.min(s.q[j]), r.1.max(s.q[j]));
            write!(self.csv, ",{},{},{},{},{}", s.q[j], qd, s.chi1[j], s.u[j], s.mode[j])?;
            if s.ident_error[j].is_finite() {
                let e = &mut self.ident[j];
                *e = (e.0 + s.ident_error[j] * s.ident_error[j], e.1 + 1);
            }
            // f64::max keeps the other operand when one is NaN.
            let m = &mut self.ekf_max[j];
            *m = (m.0.max(s.trace_p[j]), m.1.max(s.weight_norm[j]));
            if s.mode[j] == joint_mode::CONTROLLER {
                let r = &mut self.below_bound[j];
                *r = (r.0, r.1 + 1, r.2 + u64::from(s.u[j].abs() < r.0 * (1.0 - 1e-9)));
            }
        }
        if self.currents {
            for j in 0..self.n {
                write!(self.csv, ",{}", s.current[j])?;
            }
        }
        for j in 0..self.n {
            write!(self.csv, ",{}", u8::from(missed_now[j]))?;
        }
        if self.currents {
            for j in 0..self.n {
                write!(self.csv, ",{}", u8::from(bad_now[j]))?;
            }
        }
        writeln!(self.csv).context("cannot write timeseries.csv")?;
        Ok(())
    }

    /// Fallback ticks per joint so far.
    pub fn fallback_ticks(&self) -> &[u64] {
        &self.fallback_ticks
    }

    /// A motion command the reference generator accepted, applied to the
    /// reference the figures are taken against (the same function of the
    /// same edit: the same reference, bit for bit), from tick `start` to
    /// `end`: its progress is counted from `start` ([`Recorder::motion`]).
    pub fn apply(&mut self, edit: &nm_trajectory::Edit, start: u64, end: u64) -> Result<(), String> {
        self.trajectory.apply(edit, self.period, &self.limits)?;
        let m = &mut self.motion;
        (m.start_tick, m.end_tick) = (start, end.max(1));
        m.path_error = [0.0; ipc_types::MAX_JOINTS];
        Ok(())
    }

    /// The last accepted motion command's progress.
    pub fn motion(&self) -> ipc_types::MotionProgress {
        self.motion
    }

    /// The control period, s.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The latest sample's tick (0 before the first).
    pub fn tick(&self) -> u64 {
        self.next_tick.saturating_sub(1)
    }

    /// Plant time of the latest sample, s.
    pub fn time(&self) -> f64 {
        self.next_tick.saturating_sub(1) as f64 * self.period
    }

    /// Finish: per-joint and run figures.
    pub fn finish(
        &mut self,
        launch: &Launch,
        mesh: &str,
        restarts: &[u32],
    ) -> anyhow::Result<(Vec<JointResult>, RunResult)> {
        self.csv.flush().context("cannot write timeseries.csv")?;
        let robot = launch.robot();
        let joints = (0..self.n)
            .map(|j| {
                let f = self.metrics[j].figures();
                let scheme = launch.joint[j].scheme.name();
                let (q_min, q_max) = self.q_range[j];
                let [lo, hi] = robot.link[j].position_limits;
                JointResult {
                    joint: j + 1,
                    scheme: scheme.to_string(),
                    mse: f.mse,
                    // The dissertation's figures are for its references only.
                    published_mse: if launch.preset().is_some() && self.trajectory.edits() == 0 {
                        published_mse(&robot.name, scheme, j)
                    } else {
                        None
                    },
                    ident_mse: (self.ident[j].1 > 0).then(|| self.ident[j].0 / self.ident[j].1 as f64),
                    max_trace_p: Some(self.ekf_max[j].0).filter(|v| v.is_finite()),
                    max_weight_norm: Some(self.ekf_max[j].1).filter(|v| v.is_finite()),
                    below_bound_fraction: (launch.joint[j].scheme == nm_config::Scheme::Dnbc
                        && self.below_bound[j].1 > 0)
                        .then(|| self.below_bound[j].2 as f64 / self.below_bound[j].1 as f64),
                    max_abs_torque: f.max_abs_torque,
                    torque_limit: robot.link[j].effort_limit,
                    deadline_misses: self.misses[j],
                    bad_replies: self.bad_replies[j],
                    measurements_rejected: self.statuses.rejected[j],
                    no_reference: self.statuses.no_reference[j],
                    fallback_ticks: self.fallback_ticks[j],
                    restarts: restarts.get(j).copied().unwrap_or(0),
                    saturated_fraction: f.saturated_fraction,
                    mean_abs_du: f.mean_abs_du,
                    worst_window_du: f.worst_window_du,
                    worst_window_at: f.worst_window_at,
                    rms_torque: f.rms_torque,
                    ticks: f.ticks,
                    q_min,
                    q_max,
                    within_position_limits: lo <= q_min && q_max <= hi,
                }
            })
            .collect();
        // A run until stopped expected what it got.
        let expected = if launch.until_stopped() { self.received } else { launch.ticks() };
        let wall = self.first_ns.map_or(0.0, |f| (self.last_ns - f) as f64 / 1e9);
        let latency = Latency::of(&self.latency);
        let waits_to_deadline = Latency::of(&self.past_deadline)
            .map(|past_deadline_us| DeadlineWaits { ticks: self.past_deadline.count(), past_deadline_us });
        let run = RunResult {
            mesh: mesh.to_string(),
            plant: match launch.plant.backend {
                nm_config::Backend::Sim => "sim",
                nm_config::Backend::Anat => "anat",
                nm_config::Backend::External => "external",
            },
            robot: robot.name.clone(),
            clock: format!("{:?}", launch.run.clock).to_lowercase(),
            period: self.period,
            duration: launch.run.duration,
            ticks_expected: expected,
            ticks_received: self.received,
            lost_samples: self.lost,
            complete: self.received == expected && self.lost == 0,
            wall_seconds: wall,
            ticks_per_second: if wall > 0.0 { (self.received.saturating_sub(1)) as f64 / wall } else { f64::NAN },
            round_trip_us: latency,
            round_trips_over_deadline: if launch.run.clock == nm_config::ClockMode::Realtime {
                self.over_deadline
            } else {
                0
            },
            miss_causes: std::mem::take(&mut self.causes),
            waits_to_deadline,
            found_by_timed_look: std::mem::take(&mut self.timed_looks),
            plant_periods_skipped: self.plant_skipped,
            mse_of: match launch.plant.backend {
                nm_config::Backend::Sim => {
                    "true joint positions of the simulated plant against the reference trajectory"
                }
                _ => "measured joint positions (the plant reports no truth) against the reference trajectory",
            },
            hosts: launch
                .is_distributed()
                .then(|| (0..self.n).map(|j| launch.joint_host(j).unwrap_or_default().to_string()).collect()),
            remote_round_trip_us: None,
            remote_commands_in: None,
        };
        Ok((joints, run))
    }
}

#[cfg(test)]
mod tests;
