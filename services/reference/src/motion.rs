//! Motion commands (`neuromesh ctl move | follow | hold`, forwarded by the
//! launcher on `reference/motion`). In realtime each is applied to the
//! reference from [`REVISION_AHEAD`] ticks after the plant's latest tick,
//! and the windows already out that it changes are sent again with the
//! next revision; in lockstep (the plant runs as fast as the controllers,
//! ahead of any wall-clock command) from the first tick no window is out
//! for. Either way the new plan leaves the old one's position, velocity and
//! acceleration at its start. Accepted commands are kept in the run's
//! `motion.json`, with the tick each arrived at and its latency (the
//! launcher applies the same ones to the reference it takes the figures
//! against; a restarted generator replays them).

use std::path::{Path, PathBuf};

use anyhow::Context;
use ipc_types::iceoryx2::port::{notifier::Notifier, server::Server};
use ipc_types::mesh::{Ipc, REVISION_AHEAD, REVISION_GAP};
use ipc_types::{ctl_command, get_str, put_str, Mesh, MotionReply, MotionRequest, SetpointApplied};
use nm_config::Launch;
use nm_trajectory::{Edit, Limits, Motion, Planned, Trajectory};

/// `neuromesh ctl hold` without `--duration`: come to rest over this long (s).
pub const HOLD_DEFAULT_S: f64 = 1.0;

/// How long a hold asked for `requested` s takes (0: not given, the default).
pub fn hold_duration(requested: f64) -> f64 {
    if requested == 0.0 {
        HOLD_DEFAULT_S
    } else {
        requested
    }
}

/// The run's accepted motion commands, beside its resolved launch file.
pub fn motion_file(resolved_launch: &Path) -> PathBuf {
    resolved_launch.parent().unwrap_or(Path::new(".")).join("motion.json")
}

/// A motion command as `motion.json` keeps it: the edit, and when it came.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Accepted {
    #[serde(flatten)]
    pub edit: Edit,
    /// The plant's latest tick the generator had seen when it took the command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrival_tick: Option<u64>,
    /// Ticks from `arrival_tick` to the first tick whose desired position
    /// the command changes (`start_tick` + 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ticks: Option<u64>,
}

/// The accepted motion commands of a run, in order, with when each came
/// (none if the file is absent).
pub fn read_accepted(file: &Path) -> anyhow::Result<Vec<Accepted>> {
    match std::fs::read_to_string(file) {
        Ok(text) => {
            serde_json::from_str(&text).with_context(|| format!("{}: not a list of motion commands", file.display()))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(vec![]),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", file.display())),
    }
}

/// The accepted motion commands of a run, in order (none if the file is absent).
pub fn read_edits(file: &Path) -> anyhow::Result<Vec<Edit>> {
    Ok(read_accepted(file)?.into_iter().map(|a| a.edit).collect())
}

/// The reference a run has followed so far: the launch file's with every
/// accepted command of its `motion.json` applied (the logger's view; the
/// launcher applies them one by one as they are accepted).
pub fn followed(launch: &Launch, resolved: &Path) -> anyhow::Result<Trajectory> {
    let (mut tr, limits) = (launch.trajectory(), launch.limits());
    let file = motion_file(resolved);
    for edit in read_edits(&file)? {
        tr.apply(&edit, launch.run.period, &limits).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    }
    Ok(tr)
}

/// Where the mesh is when commands come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct At {
    /// The first tick no window has been published for.
    pub first_free: u64,
    /// The plant's latest tick seen, if it has started.
    pub plant: Option<u64>,
    /// Realtime: windows already out may be revised.
    pub revise: bool,
}

/// The generator's side of `reference/motion`.
pub struct Motions {
    server: Server<Ipc, MotionRequest, (), MotionReply, ()>,
    /// `plant/tick`: wakes the launcher for an answer.
    nudge: Notifier<Ipc>,
    file: PathBuf,
    edits: Vec<Accepted>,
    limits: Vec<Limits>,
    /// Each joint's acceleration limit for a streamed setpoint's motion
    /// (its velocity limit over STREAM_RAMP_S).
    stream_accel: Vec<f64>,
    period: f64,
    /// No command may start at or after this tick (the run's end).
    ticks: u64,
}

impl Motions {
    /// Serve `reference/motion`. A fresh run starts with no commands (an
    /// earlier run's file in the same directory is removed); `resume`
    /// replays the run's accepted ones onto `tr`.
    pub fn open(
        mesh: &Mesh,
        launch: &Launch,
        resolved: &Path,
        resume: bool,
        tr: &mut Trajectory,
    ) -> anyhow::Result<Self> {
        let server = mesh.motion()?.server_builder().create().context("reference: reference/motion")?;
        let file = motion_file(resolved);
        let mut m = Self {
            server,
            nudge: mesh.plant_tick()?.notifier_builder().create().context("reference: plant/tick")?,
            file,
            edits: vec![],
            limits: launch.limits(),
            stream_accel: launch.limits().iter().map(|l| l.dq / STREAM_RAMP_S).collect(),
            period: launch.run.period,
            ticks: launch.ticks(),
        };
        if resume {
            for a in read_accepted(&m.file)? {
                tr.apply(&a.edit, m.period, &m.limits)
                    .map_err(|e| anyhow::anyhow!("{}: replaying a motion command: {e}", m.file.display()))?;
                m.edits.push(a);
            }
        } else if m.file.exists() {
            std::fs::remove_file(&m.file).with_context(|| format!("cannot remove {}", m.file.display()))?;
        }
        Ok(m)
    }

    /// Answer every waiting request. Accepted commands replace `tr`; their
    /// start ticks are returned, in order (the windows from each start − 1
    /// on that are out must go again).
    pub fn serve(&mut self, tr: &mut Trajectory, at: At) -> anyhow::Result<Vec<u64>> {
        let mut starts = vec![];
        let mut answered = false;
        while let Some(req) = self.server.receive().context("reference: reference/motion")? {
            answered = true;
            let r = *req.payload();
            let reply = match self.accept(&r, tr, at) {
                Ok(reply) => {
                    starts.push(reply.start_tick);
                    reply
                }
                Err(why) => MotionReply { ok: 0, edit: 0, start_tick: 0, end_tick: 0, message: put_str(&why) },
            };
            let _ = req.send_copy(reply);
        }
        if answered {
            // The launcher takes the answer at once, not at its next wake-up.
            let _ = self.nudge.notify();
        }
        Ok(starts)
    }

    fn accept(&mut self, r: &MotionRequest, tr: &mut Trajectory, at: At) -> Result<MotionReply, String> {
        let start_tick = start_tick(at, self.last_start());
        if start_tick >= self.ticks {
            return Err(format!(
                "the run ends at t = {:.3} s, before the command could start",
                self.ticks as f64 * self.period
            ));
        }
        let edit = Edit { start_tick, motion: to_motion(r, tr.joints())? };
        let planned = tr.plan(&edit, self.period, &self.limits)?;
        let end = planned.end();
        self.record(tr, at, edit, planned).map_err(|e| format!("cannot record the command: {e}"))?;
        let end_tick = (end / self.period).round() as u64;
        Ok(MotionReply { ok: 1, edit: self.edits.len() as u32 - 1, start_tick, end_tick, message: put_str("") })
    }

    /// Wake the launcher (and the observers of `plant/tick`): an answer or
    /// an applied setpoint is waiting for it, and it must apply it to its
    /// reference before it records the command's start tick.
    pub fn nudge(&self) {
        let _ = self.nudge.notify();
    }

    /// Record accepted `edit` in motion.json, with when it came, then take
    /// its `planned` motion into `tr` (nothing changes if the file cannot be
    /// written); its latency, ticks.
    fn record(&mut self, tr: &mut Trajectory, at: At, edit: Edit, planned: Planned) -> std::io::Result<Option<u64>> {
        let latency_ticks = at.plant.map(|k| (edit.start_tick + 1).saturating_sub(k));
        self.edits.push(Accepted { edit, arrival_tick: at.plant, latency_ticks });
        if let Err(e) = self.write() {
            self.edits.pop();
            return Err(e);
        }
        tr.take(planned);
        Ok(latency_ticks)
    }

    /// The last accepted command's start tick.
    pub fn last_start(&self) -> Option<u64> {
        self.edits.last().map(|a| a.edit.start_tick)
    }

    /// Apply a streamed setpoint from the tick a command would start at now
    /// (as [`Motions::serve`]'s), by [`setpoint_move`], recorded in
    /// motion.json. The applied setpoint (seq, coalesced and flags 0: the
    /// caller's).
    pub fn apply_setpoint(
        &mut self,
        tr: &mut Trajectory,
        at: At,
        sp: &StreamTarget,
    ) -> Result<SetpointApplied, String> {
        let start_tick = start_tick(at, self.last_start());
        if start_tick >= self.ticks {
            return Err("the run ends before the setpoint could start".into());
        }
        let (planned, edit) = setpoint_move(tr, start_tick, sp, self.period, &self.limits, &self.stream_accel)?;
        let end = planned.end();
        let Motion::Setpoint { to, velocity, acceleration, duration, stop } = edit.motion.clone() else {
            unreachable!("setpoint_move makes a setpoint")
        };
        let latency_ticks =
            self.record(tr, at, edit, planned).map_err(|e| format!("cannot record the setpoint: {e}"))?;
        let fill = |v: &[f64]| {
            let mut out = [0.0; ipc_types::MAX_JOINTS];
            out[..v.len()].copy_from_slice(v);
            out
        };
        Ok(SetpointApplied {
            seq: 0,
            start_tick,
            end_tick: (end / self.period).round() as u64,
            duration,
            stop,
            latency_ticks: latency_ticks.unwrap_or(0),
            coalesced: 0,
            flags: 0,
            count: to.len() as u32,
            _reserved: 0,
            q: fill(&to),
            velocity: fill(&velocity),
            acceleration: fill(&acceleration),
        })
    }

    /// Record the newest accepted command in `motion.json`: one command a
    /// line, so that a stream's setpoints (50 a second) are appended, not
    /// the whole file rewritten each time; the first, or a file not ending
    /// as this writes it, is written whole (a temporary file renamed over it).
    fn write(&self) -> std::io::Result<()> {
        use std::io::{Seek, SeekFrom, Write};
        let line = |a: &Accepted| serde_json::to_string(a).map_err(std::io::Error::other);
        const TAIL: &[u8] = b"\n]\n";
        if self.edits.len() > 1 {
            if let Ok(mut f) = std::fs::OpenOptions::new().read(true).write(true).open(&self.file) {
                let len = f.seek(SeekFrom::End(0))?;
                let mut tail = [0u8; 3];
                if len >= 5 {
                    f.seek(SeekFrom::End(-3))?;
                    std::io::Read::read_exact(&mut f, &mut tail)?;
                }
                if tail == TAIL {
                    let last = self.edits.last().expect("more than one");
                    f.seek(SeekFrom::End(-3))?;
                    // One write: a kill leaves the file as it was or whole.
                    return f.write_all(format!(",\n{}\n]\n", line(last)?).as_bytes());
                }
            }
        }
        let body: Vec<String> = self.edits.iter().map(line).collect::<std::io::Result<_>>()?;
        let tmp = self.file.with_extension("json.tmp");
        std::fs::write(&tmp, format!("[\n{}\n]\n", body.join(",\n")))?;
        std::fs::rename(&tmp, &self.file)
    }
}

/// A streamed setpoint's acceleration limit is the joint's velocity limit
/// reached from rest in this long, s (robot files give no acceleration limit).
pub const STREAM_RAMP_S: f64 = 0.5;
/// The shortest time to reach a streamed setpoint's predicted position, s.
pub const STREAM_LEAD_S: f64 = 0.15;
/// The longest, s: past it the setpoint is refused.
pub const STREAM_MAX_S: f64 = 10.0;
/// After reaching it, the time to come to rest if no newer setpoint comes, s.
pub const STREAM_STOP_S: f64 = 0.3;

/// A streamed setpoint as the generator plans to it.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamTarget {
    /// The positions, rad or m.
    pub q: Vec<f64>,
    /// The stream's velocity and acceleration at it (from the setpoints'
    /// own times; 0 at a stream's first, and its second).
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    /// How old it is when the motion to it starts, s (0 in lockstep).
    pub age: f64,
}

/// The motion from `tr` at `start_tick` to a streamed setpoint: reach
/// where the stream will be h = age + D s later (q + v h + a h² / 2, D at
/// most STREAM_LEAD_S in h) with its velocity and acceleration there (the
/// acceleration held inside the limit), then come to rest over
/// STREAM_STOP_S, for the shortest D of
/// STREAM_LEAD_S × 1.2^i (up to STREAM_MAX_S) inside the position and
/// velocity `limits` and the acceleration limits `accel` (or the
/// reference's own acceleration at the start, if higher); if none is, the
/// same at rest at q (velocity 0). The motion, planned from `tr` (not
/// taken), and the edit. A predicted position outside the limits is held at
/// the limit with velocity 0.
pub fn setpoint_move(
    tr: &Trajectory,
    start_tick: u64,
    sp: &StreamTarget,
    period: f64,
    limits: &[Limits],
    accel: &[f64],
) -> Result<(Planned, Edit), String> {
    let n = tr.joints();
    if sp.q.len() != n || sp.velocity.len() != n || sp.acceleration.len() != n {
        return Err(format!("{} target positions for a robot of {n} joints", sp.q.len()));
    }
    for (j, (q, l)) in sp.q.iter().zip(limits).enumerate() {
        if !(l.q.0..=l.q.1).contains(q) {
            return Err(format!("joint {}: {q} is outside the robot file's limits [{}, {}]", j + 1, l.q.0, l.q.1));
        }
    }
    let t0 = start_tick as f64 * period;
    let bound: Vec<f64> = (0..n)
        .map(|j| accel.get(j).copied().unwrap_or(f64::INFINITY).max(tr.sample(j, t0).map_or(0.0, |s| s.ddq.abs())))
        .collect();
    let mut why = String::new();
    for moving in [true, false] {
        let mut d = STREAM_LEAD_S;
        while d <= STREAM_MAX_S {
            let (mut to, mut velocity, mut acceleration) = (sp.q.clone(), vec![0.0; n], vec![0.0; n]);
            if moving {
                for j in 0..n {
                    let (lo, hi) = limits[j].q;
                    // Predicted no further than the shortest lead: a longer
                    // motion (a stream's first, far from the reference) aims
                    // at the stream, and the next setpoints correct it.
                    let h = sp.age + d.min(STREAM_LEAD_S);
                    let a = sp.acceleration[j].clamp(-bound[j], bound[j]);
                    let ahead = sp.q[j] + sp.velocity[j] * h + a * h * h / 2.0;
                    if (lo..=hi).contains(&ahead) {
                        (to[j], velocity[j], acceleration[j]) = (ahead, sp.velocity[j] + a * h, a);
                    } else {
                        to[j] = ahead.clamp(lo, hi);
                    }
                }
            }
            let motion = Motion::Setpoint { to, velocity, acceleration, duration: d, stop: STREAM_STOP_S };
            let edit = Edit { start_tick, motion };
            match tr.plan(&edit, period, limits) {
                Ok(planned) => {
                    // The quintics' acceleration, sampled along them.
                    let span = planned.end() - t0;
                    let over = (0..n).find_map(|j| {
                        (0..=96).find_map(|i| {
                            let a = planned.sample(j, t0 + span * i as f64 / 96.0).ddq;
                            (a.abs() > bound[j] * 1.0001).then_some((j, a))
                        })
                    });
                    match over {
                        None => return Ok((planned, edit)),
                        Some((j, a)) => {
                            why = format!("joint {}: acceleration {a:.3} beyond its limit {:.3}", j + 1, bound[j])
                        }
                    }
                }
                Err(e) => why = e,
            }
            d *= 1.2;
        }
    }
    Err(format!("no motion of up to {STREAM_MAX_S} s reaches it inside the limits ({why})"))
}

/// The tick a command taken now starts at: in realtime REVISION_AHEAD after
/// the plant (and REVISION_GAP after the last command's start,
/// `last_start`, so one revision's windows are in before the next); else,
/// and never later than, the first tick no window is out for + 1 (windows
/// up to first_free − 1 reach x_d(first_free + 1), which a command starting
/// there leaves as it was: it changes the reference after its start only).
fn start_tick(at: At, last_start: Option<u64>) -> u64 {
    let fresh = at.first_free + 1;
    match at.plant.filter(|_| at.revise) {
        Some(k) => (k + REVISION_AHEAD).max(last_start.map_or(0, |s| s + REVISION_GAP)).min(fresh),
        None => fresh,
    }
}

/// The motion a request asks for; a FOLLOW's waypoint file is read here.
fn to_motion(r: &MotionRequest, n: usize) -> Result<Motion, String> {
    match r.command {
        ctl_command::MOVE => {
            Ok(Motion::Move { to: r.to[..(r.count as usize).min(r.to.len())].to_vec(), duration: r.duration })
        }
        ctl_command::HOLD => Ok(Motion::Hold { duration: hold_duration(r.duration) }),
        ctl_command::FOLLOW => {
            let path = get_str(&r.path);
            let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {path}: {e}"))?;
            let (mut points, _) =
                nm_config::parse_csv(&text, n).map_err(|(line, m)| format!("{path}: line {line}: {m}"))?;
            // The first row is reached after the blend; the others keep their spacing.
            let t0 = points[0].t;
            for p in &mut points {
                p.t = r.duration + (p.t - t0);
            }
            Ok(Motion::Follow { points })
        }
        other => Err(format!("not a motion command: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_starts_a_few_ticks_after_the_plant_in_realtime_and_after_the_windows_out_in_lockstep() {
        let at = |plant, revise| At { first_free: 1000, plant, revise };
        assert_eq!(start_tick(at(Some(800), true), None), 800 + REVISION_AHEAD);
        // Two commands close together: the second one REVISION_GAP after the first.
        assert_eq!(start_tick(at(Some(801), true), Some(803)), 803 + REVISION_GAP);
        assert_eq!(start_tick(at(Some(900), true), Some(803)), 900 + REVISION_AHEAD);
        // The lead short (a resumed generator): nothing out to revise that far.
        assert_eq!(start_tick(at(Some(999), true), None), 1001);
        // Lockstep, or no plant yet: after what is out.
        assert_eq!(start_tick(at(Some(800), false), None), 1001);
        assert_eq!(start_tick(at(None, true), None), 1001);
    }

    fn limits() -> Vec<Limits> {
        vec![Limits { q: (-3.0, 3.0), dq: 10.0 }; 2]
    }

    #[test]
    fn a_setpoint_is_reached_where_the_stream_will_be_with_its_velocity_and_then_rest_inside_the_limits() {
        let (t, lim) = (0.0025, limits());
        let tr = Trajectory::two_dof();
        let accel: Vec<f64> = lim.iter().map(|l| l.dq / STREAM_RAMP_S).collect();
        // A stream near the reference, moving as it does.
        let start = 4000;
        let here: Vec<_> = (0..2).map(|j| tr.sample(j, start as f64 * t).unwrap()).collect();
        let sp = StreamTarget {
            q: here.iter().map(|s| s.q + 0.01).collect(),
            velocity: here.iter().map(|s| s.dq).collect(),
            acceleration: here.iter().map(|s| s.ddq).collect(),
            age: 0.01,
        };
        let (planned, edit) = setpoint_move(&tr, start, &sp, t, &lim, &accel).unwrap();
        let end = planned.end();
        let next = tr.with(&edit, t, &lim).unwrap().0;
        let Motion::Setpoint { to, velocity, acceleration, duration, stop } = &edit.motion else { panic!("{edit:?}") };
        assert_eq!((*duration, *stop), (STREAM_LEAD_S, STREAM_STOP_S), "the shortest lead does it");
        let t0 = start as f64 * t;
        for j in 0..2 {
            // Where the stream will be STREAM_LEAD_S after the start, with its velocity and acceleration.
            let (h, a) = (sp.age + STREAM_LEAD_S, sp.acceleration[j]);
            assert!((to[j] - (sp.q[j] + sp.velocity[j] * h + a * h * h / 2.0)).abs() < 1e-12);
            assert!((velocity[j] - (sp.velocity[j] + a * h)).abs() < 1e-12 && acceleration[j] == a);
            let at = next.sample(j, t0 + duration).unwrap();
            assert!((at.q - to[j]).abs() < 1e-9 && (at.dq - velocity[j]).abs() < 1e-9, "{at:?}");
            assert!((at.ddq - a).abs() < 1e-6, "{at:?}");
            // Position, velocity and acceleration carry on from the reference.
            let (a, b) = (tr.sample(j, t0).unwrap(), next.sample(j, t0).unwrap());
            assert!((a.q - b.q).abs() < 1e-12 && (a.dq - b.dq).abs() < 1e-9 && (a.ddq - b.ddq).abs() < 1e-6);
            // At rest STREAM_STOP_S later, and after.
            let rest = next.sample(j, end + 1.0).unwrap();
            assert!(rest.dq.abs() < 1e-12 && (end - (t0 + duration + stop)).abs() < 1e-9, "{rest:?}");
            for i in 0..=200 {
                let s = next.sample(j, t0 + (end - t0) * i as f64 / 200.0).unwrap();
                assert!(s.dq.abs() <= lim[j].dq && s.ddq.abs() <= accel[j] * 1.0001, "{s:?}");
            }
        }
        // A step in the setpoints takes longer than the lead, inside the acceleration limit.
        let far = StreamTarget { q: vec![2.5, -2.5], velocity: vec![0.0; 2], acceleration: vec![0.0; 2], age: 0.0 };
        let (_, edit) = setpoint_move(&tr, start, &far, t, &lim, &accel).unwrap();
        let Motion::Setpoint { duration, .. } = edit.motion else { unreachable!() };
        assert!(duration > STREAM_LEAD_S, "{duration}");
        // Outside the limits: refused, naming the joint.
        let out = StreamTarget { q: vec![0.0, 3.5], velocity: vec![0.0; 2], acceleration: vec![0.0; 2], age: 0.0 };
        let e = setpoint_move(&tr, start, &out, t, &lim, &accel).unwrap_err();
        assert!(e.contains("joint 2") && e.contains("outside"), "{e}");
    }

    #[test]
    fn motion_json_keeps_when_a_command_came_and_reads_the_files_of_before() {
        let a = Accepted {
            edit: Edit { start_tick: 803, motion: Motion::Hold { duration: 1.0 } },
            arrival_tick: Some(800),
            latency_ticks: Some(4),
        };
        let text = serde_json::to_string(&vec![a.clone()]).unwrap();
        assert_eq!(serde_json::from_str::<Vec<Accepted>>(&text).unwrap(), vec![a]);
        let old = r#"[{"start_tick": 12, "kind": "hold", "duration": 1.0}]"#;
        let read: Vec<Accepted> = serde_json::from_str(old).unwrap();
        assert_eq!((read[0].edit.start_tick, read[0].arrival_tick), (12, None));
    }
}
