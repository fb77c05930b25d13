//! The ANAT over its RS-485 link (docs/anat-protocol.md): each period one
//! frame out (`'='` + one PWM byte per card), one 5-byte reply per card back.
//!
//! Safety first: a torque that is not finite is never encoded; a tripped
//! limit switch, a position outside the workspace, a stuck encoder, a lost
//! device or too many bad periods in a row stop the motors (a zero-PWM
//! frame), latch the fault and return it — the gateway reports it to the
//! mesh and exits. Dropping the plant (any exit) sends a last zero frame.

pub mod link;

use std::time::Duration;

use link::{open_serial, Link};
use nm_anat::{JointWire, LinkFault, ReplyDecoder};
use nm_config::Launch;
use nm_plant::{FaultKind, Guard, Pacing, Plant, PlantFault, Readings};
use serialport::TTYPort;

/// The ANAT robot driven through a serial port.
pub struct AnatPlant {
    port: String,
    link: Link<TTYPort>,
    decoder: ReplyDecoder,
    wires: Vec<JointWire>,
    names: Vec<String>,
    frame: Vec<u8>,
    reply: Vec<u8>,
    zero_frame: Vec<u8>,
    reply_timeout: f64,
    quiet_gap: f64,
    /// A complete reply sooner than this after the frame was sent cannot be
    /// its answer (the line is slower): it is a late answer to an earlier
    /// frame, and using it would put the loop a period behind. 0: no check
    /// (a virtual device that does not pace its replies).
    min_reply_time: f64,
    max_bad: u64,
    /// The interface's rules, and the latched fault: from then on only
    /// zero frames go out.
    guard: Guard,
    period: f64,
    /// Periods exchanged since the start-up frame: this reading is at k T.
    k: u64,
    /// The last period was bad: wait for a quiet line before the next frame.
    resync: bool,
    /// Joints whose last reply was bad (bit j): their reading is held.
    stale: u8,
    /// The start-up frames have been answered.
    started: bool,
}

/// The reply deadline when the launch file gives none: the frame's and the
/// reply's time on the line plus 1.5 ms for the cards and the OS, at most 0.9 T.
pub fn default_reply_timeout(n: usize, baud: u32, period: f64) -> f64 {
    (nm_anat::exchange_time(n, baud) + 1.5e-3).min(0.9 * period)
}

/// The least time a complete reply can take on the line: 80 % of the
/// frame's and the replies' bit time; 0 for a virtual device that answers
/// at once (`[plant.virtual] line_rate = false`).
pub fn min_reply_time(launch: &Launch, n: usize, baud: u32) -> f64 {
    let virtual_unpaced = launch.plant.serial.as_ref().is_some_and(|s| s.port == nm_config::VIRTUAL_PORT)
        && launch.plant.virtual_device.as_ref().is_some_and(|v| !v.line_rate);
    if virtual_unpaced {
        0.0
    } else {
        0.8 * nm_anat::exchange_time(n, baud)
    }
}

impl AnatPlant {
    /// Open `port` (None: the launch file's `[plant.serial] port`; the
    /// launcher passes the virtual device's tty). The first [`Plant::read`]
    /// reads the arm's start position with a zero-PWM frame, so it is fresh
    /// when the first tick starts.
    pub fn open(launch: &Launch, port: Option<&str>) -> anyhow::Result<Self> {
        let serial =
            launch.plant.serial.as_ref().ok_or_else(|| anyhow::anyhow!("backend \"anat\" needs [plant.serial]"))?;
        let port = port.unwrap_or(&serial.port);
        if port == nm_config::VIRTUAL_PORT {
            anyhow::bail!(
                "plant.serial.port = \"virtual\": the launcher starts the virtual device and passes its tty with --port"
            );
        }
        let robot = launch.robot();
        let wires = launch.anat_wires();
        let n = wires.len();
        let period = launch.run.period;
        let decoder = ReplyDecoder::new(wires.clone(), serial.decoder, period)
            .map_err(|e| anyhow::anyhow!("[plant.serial]: {e}"))?;
        let tty = open_serial(port, serial.baud, Duration::from_millis(10))?;
        let mut zero_frame = vec![0u8; 1 + n];
        nm_anat::encode_command(&wires, &vec![0.0; n], &mut zero_frame).map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(Self {
            port: port.to_string(),
            link: Link::new(tty),
            decoder,
            names: robot.link.iter().map(|l| l.name.clone()).collect(),
            wires,
            frame: vec![0u8; 1 + n],
            reply: vec![0u8; nm_anat::CARD_BYTES * n],
            zero_frame,
            reply_timeout: serial.reply_timeout.unwrap_or_else(|| default_reply_timeout(n, serial.baud, period)),
            quiet_gap: Link::<TTYPort>::default_quiet_gap(serial.baud),
            min_reply_time: min_reply_time(launch, n, serial.baud),
            max_bad: serial.max_bad_periods as u64,
            guard: Guard::new(format!("ANAT on {port}"), n),
            period,
            k: 0,
            resync: false,
            stale: 0,
            started: false,
        })
    }

    /// The start-up frames: motors off, read where the arm is.
    fn start_up(&mut self) -> Result<(), PlantFault> {
        let zero = vec![0.0; self.wires.len()];
        for _ in 0..10 {
            if self.exchange(&zero, self.period)? {
                self.started = true;
                return Ok(());
            }
        }
        let what = "no good reply to 10 start-up frames (is the robot powered and on this port?)".to_string();
        Err(self.trip(0, FaultKind::LinkLost, what))
    }

    fn joint_name(&self, joint: usize) -> String {
        format!("joint {joint} ({})", self.names.get(joint - 1).map_or("?", |s| s.as_str()))
    }

    /// Send the zero-PWM frame: Ok, or what state the motors were left in.
    fn zero_pwm(&mut self) -> Result<(), String> {
        match self.link.transact(&self.zero_frame, &mut self.reply, self.reply_timeout, 0.0) {
            Ok(_) => Ok(()),
            Err(e) => Err(format!(
                "zero PWM could not be sent ({e}): the cards hold their last PWM unless their own watchdog stops them"
            )),
        }
    }

    /// Latch a fault, stop the motors, return the fault.
    fn trip(&mut self, joint: u32, kind: FaultKind, what: String) -> PlantFault {
        let stopped = self.zero_pwm().map_or_else(|e| e, |()| "motors stopped (zero PWM sent)".to_string());
        let f = PlantFault::new(joint, kind, format!("ANAT on {}: {what}; {stopped}", self.port));
        self.guard.fail(f)
    }

    /// One frame and its reply; Ok(whether the period was good).
    fn exchange(&mut self, u: &[f64], period: f64) -> Result<bool, PlantFault> {
        if let Err(e) = nm_anat::encode_command(&self.wires, u, &mut self.frame) {
            let joint = match e {
                nm_anat::WireError::NonFiniteTorque { joint, .. } | nm_anat::WireError::Config { joint, .. } => {
                    joint as u32
                }
                _ => 0,
            };
            return Err(self.trip(joint, FaultKind::NonFiniteCommand, format!("command refused: {e}")));
        }
        self.decoder.commanded(u);
        if self.resync {
            // Stale bytes of a late reply may still be on their way: let them
            // land and drop them, so this period's reply starts aligned.
            self.drain_until_quiet();
        }
        let sent = std::time::Instant::now();
        let outcome = match self.link.transact(&self.frame, &mut self.reply, self.reply_timeout, self.quiet_gap) {
            Ok(o) => o,
            Err(e) => {
                let since = self.decoder.consecutive_bad_periods() + 1;
                return Err(self.trip(
                    0,
                    FaultKind::LinkLost,
                    format!("device lost: {e} ({since} periods after the last good reply)"),
                ));
            }
        };
        let expected = self.reply.len();
        let early = outcome.complete(expected) && sent.elapsed().as_secs_f64() - self.quiet_gap < self.min_reply_time;
        let period_outcome = if outcome.complete(expected) && !early {
            self.decoder.decode(&self.reply, period)
        } else {
            self.decoder.record_wrong_length(outcome.got + usize::from(outcome.extra), period)
        };
        for f in period_outcome.faults(self.wires.len()) {
            match f {
                LinkFault::LimitSwitch { joint, upper } => {
                    let which = if upper { "upper" } else { "lower" };
                    let what = format!("{}: {which} limit switch tripped", self.joint_name(joint));
                    return Err(self.trip(joint as u32, FaultKind::LimitSwitch, what));
                }
                LinkFault::EncoderStuck { joint } => {
                    let what =
                        format!("{}: encoder stuck (no count change under a large command)", self.joint_name(joint));
                    return Err(self.trip(joint as u32, FaultKind::EncoderStuck, what));
                }
                _ => {}
            }
        }
        if period_outcome.is_good() {
            let q = self.decoder.q();
            for (j, w) in self.wires.iter().enumerate() {
                let (lo, hi) = w.position_limits;
                if !(lo..=hi).contains(&q[j]) {
                    let what = format!(
                        "{}: position {:.4} outside its workspace [{lo:.4}, {hi:.4}]",
                        self.joint_name(j + 1),
                        q[j]
                    );
                    return Err(self.trip(j as u32 + 1, FaultKind::Workspace, what));
                }
            }
        }
        self.resync = !period_outcome.is_good();
        self.stale = period_outcome.bad_cards;
        if !period_outcome.is_good() {
            let total = self.decoder.bad_periods();
            if total <= 5 || total.is_multiple_of(100) {
                let why = period_outcome.faults(self.wires.len()).next().map_or("?".to_string(), |f| format!("{f:?}"));
                let why = if early {
                    "a reply sooner than the line allows: a late answer to an earlier frame".to_string()
                } else {
                    why
                };
                eprintln!(
                    "gateway: ANAT bad period #{total}: {why} ({} of {expected} bytes{})",
                    outcome.got,
                    if outcome.extra { " and more" } else { "" }
                );
            }
        }
        let bad = self.decoder.consecutive_bad_periods();
        if bad >= self.max_bad {
            let last =
                period_outcome.faults(self.wires.len()).next().map_or("bad replies".to_string(), |f| format!("{f:?}"));
            let what = format!("{bad} consecutive bad periods (last: {last}; got {} of {expected} bytes)", outcome.got);
            return Err(self.trip(0, FaultKind::BadPeriods, what));
        }
        Ok(period_outcome.is_good())
    }
}

impl AnatPlant {
    /// Read and drop input until the line has been quiet long enough for an
    /// answer still on its way to have landed (the least reply time plus the
    /// quiet gap), giving up after two reply timeouts. I/O errors surface on
    /// the next transaction.
    fn drain_until_quiet(&mut self) {
        use link::Port;
        let window = Duration::from_secs_f64(self.min_reply_time + self.quiet_gap);
        let give_up = std::time::Instant::now() + Duration::from_secs_f64(2.0 * self.reply_timeout);
        let mut scratch = [0u8; 64];
        while std::time::Instant::now() < give_up {
            let quiet_until = (std::time::Instant::now() + window).min(give_up);
            match self.link.port_mut().read_until(&mut scratch, quiet_until) {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
        }
    }
}

impl Plant for AnatPlant {
    fn joints(&self) -> usize {
        self.wires.len()
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn pacing(&self) -> Pacing {
        Pacing::Caller
    }
    /// The last reply's reading: each period's frame and reply are one
    /// exchange, made by [`Plant::write`].
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
        self.guard.read()?;
        if !self.started {
            self.start_up()?;
        }
        r.time = self.k as f64 * self.period;
        r.q.copy_from_slice(self.decoder.q());
        r.dq.copy_from_slice(self.decoder.dq());
        r.current.copy_from_slice(self.decoder.current());
        for (j, (fresh, bad)) in r.fresh.iter_mut().zip(r.bad.iter_mut()).enumerate() {
            *fresh = self.stale & (1 << j) == 0;
            *bad = self.decoder.bad_replies()[j].min(u32::MAX as u64) as u32;
        }
        Ok(())
    }
    /// The cards report what they measure, nothing more.
    fn truth(&self, _q: &mut [f64], _dq: &mut [f64]) -> bool {
        false
    }
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        if let Err(f) = self.guard.write(u) {
            let _ = self.zero_pwm();
            return Err(f);
        }
        self.k += 1;
        let period = self.period;
        self.exchange(u, period).map(|_| ())
    }
    fn stop(&mut self) -> Result<(), PlantFault> {
        if !self.guard.stop() {
            return Ok(());
        }
        self.zero_pwm()
            .map_err(|e| PlantFault::new(0, FaultKind::LinkLost, format!("ANAT on {}: stop: {e}", self.port)))
    }
}

impl Drop for AnatPlant {
    /// Whatever ends the gateway, the motors are left at zero PWM.
    fn drop(&mut self) {
        let _ = self.link.transact(&self.zero_frame, &mut self.reply, self.reply_timeout, 0.0);
    }
}
