//! The ANAT over its RS-485 link (docs/anat-protocol.md): each period one
//! frame out (`'='` + one PWM byte per card), one 5-byte reply per card back.
//!
//! Safety first: a torque that is not finite is never encoded; a tripped
//! limit switch, a position outside the workspace, a stuck encoder, a lost
//! device or too many bad periods in a row stop the motors (a zero-PWM
//! frame), latch the fault and return it — the gateway reports it to the
//! mesh and exits. Dropping the plant (any exit) sends a last zero frame.

#![forbid(unsafe_code)]

pub mod latency;
pub mod link;
mod startup;

use std::time::{Duration, Instant};

use link::{open_serial, Link, TransactOutcome};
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
    /// What comes back each period: the echo of the frame (with `echo`),
    /// then the cards' `5 n` reply bytes.
    rx: Vec<u8>,
    zero_frame: Vec<u8>,
    /// The line echoes the frame (`[plant.serial] echo`): its 1 + n bytes
    /// are read back, and checked, before the cards' reply.
    echo: bool,
    /// Bytes of echo before the reply: 1 + n with `echo`, else 0.
    echo_len: usize,
    reply_timeout: f64,
    /// The reply timeout is the default: the start-up measurement may raise it.
    default_timeout: bool,
    /// The frame's and the replies' time on the line, s.
    line_time: f64,
    /// The longest reply time the start-up frames measured, s.
    measured: Option<f64>,
    /// A USB adapter's latency timer (sysfs), if the port has one.
    timer: Option<latency::LatencyTimer>,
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
/// reply's time on the line, plus the echo's if the line echoes, plus 1.5 ms
/// for the cards and the OS, at most 0.9 T. (On a half-duplex bus the echo
/// is the frame itself crossing the line and adds no line time; counting it
/// is margin for adapters that pass it on later, at the same 0.9 T cap.)
pub fn default_reply_timeout(n: usize, baud: u32, period: f64, echo: bool) -> f64 {
    let echo_time = if echo { nm_anat::line_time(1 + n, baud) } else { 0.0 };
    (nm_anat::exchange_time(n, baud) + echo_time + 1.5e-3).min(0.9 * period)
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
        let echo_len = if serial.echo { 1 + n } else { 0 };
        Ok(Self {
            port: port.to_string(),
            link: Link::new(tty),
            decoder,
            names: robot.link.iter().map(|l| l.name.clone()).collect(),
            wires,
            frame: vec![0u8; 1 + n],
            rx: vec![0u8; echo_len + nm_anat::CARD_BYTES * n],
            zero_frame,
            echo: serial.echo,
            echo_len,
            reply_timeout: serial
                .reply_timeout
                .unwrap_or_else(|| default_reply_timeout(n, serial.baud, period, serial.echo)),
            default_timeout: serial.reply_timeout.is_none(),
            line_time: nm_anat::exchange_time(n, serial.baud),
            measured: None,
            timer: startup::timer_of(port),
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

    /// The reply timeout in force, s: the launch file's, or the default
    /// (raised by the start-up measurement if the line needed it).
    pub fn reply_timeout(&self) -> f64 {
        self.reply_timeout
    }

    /// The longest reply time the start-up frames measured, s (None before them).
    pub fn measured_reply_time(&self) -> Option<f64> {
        self.measured
    }

    fn joint_name(&self, joint: usize) -> String {
        format!("joint {joint} ({})", self.names.get(joint - 1).map_or("?", |s| s.as_str()))
    }

    /// Send the zero-PWM frame: Ok, or what state the motors were left in.
    fn zero_pwm(&mut self) -> Result<(), String> {
        match self.link.transact(&self.zero_frame, &mut self.rx, self.reply_timeout, 0.0) {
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
        let sent = Instant::now();
        let outcome = match self.link.transact(&self.frame, &mut self.rx, self.reply_timeout, self.quiet_gap) {
            Ok(o) => o,
            Err(e) => return Err(self.lost(e)),
        };
        let complete = outcome.complete(self.rx.len());
        let rx = if !complete {
            Rx::Unusable(None)
        } else if sent.elapsed().as_secs_f64() - self.quiet_gap < self.min_reply_time {
            Rx::Unusable(Some("a reply sooner than the line allows: a late answer to an earlier frame".to_string()))
        } else if let Some(why) = self.echo_mismatch() {
            Rx::Unusable(Some(why))
        } else {
            Rx::Reply
        };
        self.judge(rx, outcome, period)
    }

    /// The device gone: the fault, the motors stopped if they still can be.
    fn lost(&mut self, e: std::io::Error) -> PlantFault {
        let since = self.decoder.consecutive_bad_periods() + 1;
        let what = format!("device lost: {e} ({since} periods after the last good reply)");
        self.trip(0, FaultKind::LinkLost, what)
    }

    /// With `echo`: why the bytes read back are not the frame just sent, if they are not.
    fn echo_mismatch(&self) -> Option<String> {
        let back = &self.rx[..self.echo_len];
        (back != &self.frame[..self.echo_len]).then(|| {
            format!(
                "the echo is not the frame sent (sent {}, read back {}): a collision on the bus?",
                hex(&self.frame),
                hex(back)
            )
        })
    }

    /// What a period's bytes gave: decode the reply (or count the period
    /// bad), act on the faults, say why a period was bad, stop after too
    /// many bad periods in a row (once started); Ok(whether it was good).
    fn judge(&mut self, rx: Rx, outcome: TransactOutcome, period: f64) -> Result<bool, PlantFault> {
        let n = self.wires.len();
        let expected = self.rx.len();
        let (period_outcome, why) = match rx {
            Rx::Reply => (self.decoder.decode(&self.rx[self.echo_len..], period), None),
            Rx::Unusable(why) => {
                let got = outcome.got.saturating_sub(self.echo_len) + usize::from(outcome.extra);
                (self.decoder.record_wrong_length(got, period), why)
            }
        };
        for f in period_outcome.faults(n) {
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
        let why = why.unwrap_or_else(|| period_outcome.faults(n).next().map_or("?".to_string(), |f| format!("{f:?}")));
        let bytes = format!(
            "{} of {expected} bytes{}{}",
            outcome.got,
            if outcome.extra { " and more" } else { "" },
            if self.echo { format!(", the echo's {} included", self.echo_len) } else { String::new() }
        );
        if !period_outcome.is_good() {
            let total = self.decoder.bad_periods();
            if total <= 5 || total.is_multiple_of(100) {
                eprintln!("gateway: ANAT bad period #{total}: {why} ({bytes})");
            }
        }
        let bad = self.decoder.consecutive_bad_periods();
        if self.started && bad >= self.max_bad {
            let late = if outcome.got < expected { self.late_hint() } else { String::new() };
            let what = format!("{bad} consecutive bad periods (last: {why}; got {bytes}){late}");
            return Err(self.trip(0, FaultKind::BadPeriods, what));
        }
        Ok(period_outcome.is_good())
    }

    /// For a stop on replies that were not in time: the figures, and where to look.
    fn late_hint(&self) -> String {
        let measured = self.measured.map_or("not measured".to_string(), |m| format!("{:.2} ms", m * 1e3));
        format!(
            ": the replies were not in within the reply timeout of {:.2} ms (T = {:.1} ms; the line takes {:.2} ms; \
             the start-up frames' replies took up to {measured}); if the adapter's latency varies, {}",
            self.reply_timeout * 1e3,
            self.period * 1e3,
            self.line_time * 1e3,
            latency::how_to_fix(&self.port)
        )
    }
}

/// What one transaction brought back, before the cards' bytes are looked at.
enum Rx {
    /// The echo as sent (if any), then exactly the cards' `5 n` bytes, in time.
    Reply,
    /// Not to be decoded; why, if it is not just the wrong length.
    Unusable(Option<String>),
}

/// Bytes as hex, space-separated.
fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect::<Vec<_>>().join(" ")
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
        let _ = self.link.transact(&self.zero_frame, &mut self.rx, self.reply_timeout, 0.0);
    }
}
