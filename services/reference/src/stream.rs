//! Streamed setpoints (`reference/setpoints`: `neuromesh ctl stream`,
//! `examples/python/stream_setpoints.py`): at any rate, with any jitter,
//! the newest setpoint is turned into a motion from the reference's
//! position, velocity and acceleration to where the stream will be, with
//! its velocity, then to rest, inside the joints' limits
//! ([`crate::motion::setpoint_move`]). The stream's velocity and a
//! setpoint's age come from the setpoints' own times: the arrival jitter
//! does not reach the reference.
//! In realtime one is applied at most every REVISION_GAP ticks (those that
//! came between are replaced by the newest: counted as coalesced); each
//! applied one goes out on `reference/applied` for the launcher.

use anyhow::Context;
use ipc_types::iceoryx2::port::{publisher::Publisher, subscriber::Subscriber};
use ipc_types::mesh::{Ipc, REVISION_AHEAD, REVISION_GAP};
use ipc_types::{setpoint_flags, Mesh, Setpoint, SetpointApplied};
use nm_trajectory::Trajectory;

use crate::motion::{At, Motions, StreamTarget};

/// A stream is new when no setpoint came for this long, ns.
const NEW_STREAM_NS: u64 = 1_000_000_000;

/// The stream's velocity and acceleration are fitted to its setpoints of
/// this long, s, of its own time (at 50 Hz the last 6 or so).
const FIT_S: f64 = 0.1;

/// The velocity and acceleration at the newest of `recent` (times
/// increasing) of the least-squares quadratic in time through them, per
/// joint: a single interval's divided differences took the rows' rounding
/// and timing into the reference as a wobble of its acceleration. Two
/// setpoints give a velocity only, one neither.
fn fit(recent: &[Setpoint]) -> (Vec<f64>, Vec<f64>) {
    let last = recent.last().expect("the newest is in");
    let n = last.targets().len();
    if recent.len() < 2 {
        return (vec![0.0; n], vec![0.0; n]);
    }
    let t = |p: &Setpoint| p.t - last.t;
    if recent.len() == 2 {
        let (a, b) = (&recent[0], &recent[1]);
        let v = b.targets().iter().zip(a.targets()).map(|(q1, q0)| (q1 - q0) / (b.t - a.t)).collect();
        return (v, vec![0.0; n]);
    }
    // Normal equations of q ≈ c0 + c1 τ + c2 τ², τ = t − t_newest.
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in recent {
        let x = nalgebra::Vector3::new(1.0, t(p), t(p) * t(p));
        m += x * x.transpose();
    }
    let Some(inv) = m.try_inverse() else { return (vec![0.0; n], vec![0.0; n]) };
    (0..n)
        .map(|j| {
            let rhs = recent.iter().fold(nalgebra::Vector3::zeros(), |acc, p| {
                acc + nalgebra::Vector3::new(1.0, t(p), t(p) * t(p)) * p.targets()[j]
            });
            let c = inv * rhs;
            (c[1], 2.0 * c[2])
        })
        .unzip()
}

/// The generator's side of `reference/setpoints`.
pub struct Stream {
    setpoints: Subscriber<Ipc, Setpoint, ()>,
    applied: Publisher<Ipc, SetpointApplied, ()>,
    joints: usize,
    period: f64,
    /// The newest setpoint not yet applied, its velocity and acceleration,
    /// and how many it replaced.
    pending: Option<(Setpoint, Vec<f64>, Vec<f64>)>,
    replaced: u32,
    /// The stream's setpoints of the last FIT_S of its own time, the newest last.
    recent: Vec<Setpoint>,
    /// The least (arrival − client's time) of the stream, s: the client's
    /// clock on the generator's, as of the least delayed setpoint.
    offset: f64,
    /// When the last setpoint came (monotonic ns), for FIRST.
    last_came_ns: Option<u64>,
    first_pending: bool,
    /// Setpoints refused so far (said on standard error, the first of each run of them).
    refused: u64,
}

impl Stream {
    pub fn open(mesh: &Mesh, joints: usize, period: f64) -> anyhow::Result<Self> {
        let ctx = "reference: reference/setpoints, reference/applied";
        Ok(Self {
            setpoints: mesh.setpoints()?.subscriber_builder().create().context(ctx)?,
            applied: mesh.applied()?.publisher_builder().create().context(ctx)?,
            joints,
            period,
            pending: None,
            replaced: 0,
            recent: Vec::new(),
            offset: f64::INFINITY,
            last_came_ns: None,
            first_pending: false,
            refused: 0,
        })
    }

    /// Take the setpoints that came; apply the newest if it may start now
    /// (in realtime: REVISION_GAP after the last command's start, so the
    /// controllers have taken the last revision). Its start tick, if applied.
    pub fn serve(&mut self, motions: &mut Motions, tr: &mut Trajectory, at: At) -> anyhow::Result<Option<u64>> {
        while let Some(s) = self.setpoints.receive().context("reference: reference/setpoints")?.map(|s| *s) {
            let now = nm_runtime::monotonic_ns();
            let new_stream = self.last_came_ns.is_none_or(|t| now - t > NEW_STREAM_NS)
                || self.recent.last().is_none_or(|p| s.t <= p.t || p.count != s.count);
            if new_stream {
                self.first_pending |= self.last_came_ns.is_none_or(|t| now - t > NEW_STREAM_NS);
                self.recent.clear();
                self.offset = f64::INFINITY;
            }
            self.last_came_ns = Some(now);
            self.offset = self.offset.min(now as f64 * 1e-9 - s.t);
            self.recent.retain(|p| s.t - p.t <= FIT_S);
            self.recent.push(s);
            let (velocity, acceleration) = fit(&self.recent);
            if self.pending.is_some() {
                self.replaced += 1;
            }
            // The stream's end is at rest: the reference comes to rest at it.
            let n = s.targets().len();
            self.pending = Some(match s.flags & setpoint_flags::END {
                0 => (s, velocity, acceleration),
                _ => (s, vec![0.0; n], vec![0.0; n]),
            });
        }
        if self.pending.is_none() {
            return Ok(None);
        }
        if let (Some(k), true, Some(last)) = (at.plant, at.revise, motions.last_start()) {
            if k + REVISION_AHEAD < last + REVISION_GAP {
                return Ok(None); // the next wake-up; a newer setpoint may replace it
            }
        }
        let Some((sp, velocity, acceleration)) = self.pending.take() else { return Ok(None) };
        let replaced = std::mem::take(&mut self.replaced);
        if sp.count as usize != self.joints {
            return Ok(self.refuse(&sp, &format!("{} positions for a robot of {} joints", sp.count, self.joints)));
        }
        // Its age when the motion starts, REVISION_AHEAD ticks from now (lockstep: none).
        let age = match at.revise {
            true => {
                nm_runtime::monotonic_ns() as f64 * 1e-9 - (sp.t + self.offset) + (REVISION_AHEAD as f64) * self.period
            }
            false => 0.0,
        };
        let target = StreamTarget { q: sp.targets().to_vec(), velocity, acceleration, age: age.max(0.0) };
        match motions.apply_setpoint(tr, at, &target) {
            Ok(mut a) => {
                a.seq = sp.seq;
                a.coalesced = replaced;
                a.flags = sp.flags & setpoint_flags::END;
                if std::mem::take(&mut self.first_pending) {
                    a.flags |= setpoint_flags::FIRST;
                }
                self.refused = 0;
                self.applied.send_copy(a).context("reference: reference/applied")?;
                motions.nudge();
                Ok(Some(a.start_tick))
            }
            Err(why) => Ok(self.refuse(&sp, &why)),
        }
    }

    /// A setpoint the generator cannot follow changes nothing (the reference
    /// goes on to the last one applied); said once per run of refusals.
    fn refuse(&mut self, sp: &Setpoint, why: &str) -> Option<u64> {
        if self.refused == 0 {
            eprintln!("reference: streamed setpoint {} {:?} refused: {why}", sp.seq, sp.targets());
        }
        self.refused += 1;
        None
    }
}
