//! The start-up frames (docs/anat-protocol.md, "Start-up"): zero PWM, to
//! read where the arm is before the first tick — and to check the line on
//! the way. The first reply tells whether the line echoes as the launch file
//! says (`[plant.serial] echo`); the replies' times, measured with a
//! generous timeout, tell whether the adapter answers in time for the
//! period. Too slow: the gateway lowers a USB adapter's latency if it may
//! (its latency timer, or the low-latency flag), raises a default reply
//! timeout if that still fits in the period, or stops with the figures and
//! the fix — never a run that stops a second later on "5 consecutive bad
//! periods" without saying why.

use nm_plant::{FaultKind, PlantFault};

use crate::latency::{self, LatencyTimer};
use crate::link::TransactOutcome;
use crate::{hex, AnatPlant, Rx};

/// Start-up frames whose reply time is measured in a round: one. Each is
/// a period of zero PWM for the arm (the virtual device steps its plant once
/// per frame): three made the lift fall 1 mm more before the first tick and
/// its tracking MSE 15 times worse over the run. A reply time that does not
/// fit is measured again; an FTDI adapter's latency timer, which delays
/// each reply by a different share of it, is read from sysfs instead.
pub const PROBES: usize = 1;
/// Start-up frames sent at most before the gateway gives up.
pub const TRIES: usize = 10;
/// Kept between the longest start-up reply and the reply timeout, s: the
/// replies of a run vary more than three of them show.
pub const LATENCY_MARGIN: f64 = 0.5e-3;
/// A start-up frame's reply is waited for this long at least, s (an FTDI
/// adapter's latency timer can be up to 255 ms; its default is 16).
const PROBE_TIMEOUT: f64 = 0.1;

/// Whether the measured reply time fits.
#[derive(Debug, PartialEq)]
enum Fit {
    Fits,
    /// Into a default timeout raised to this (s).
    Raised(f64),
    TooSlow,
}

impl AnatPlant {
    /// The start-up frames: motors off, read where the arm is, check the
    /// echo and the reply time.
    pub(crate) fn start_up(&mut self) -> Result<(), PlantFault> {
        let mut tried = self.lower_timer_if_too_long();
        // A reply time that does not fit is measured once more before it
        // counts (the first frames can meet a cold device or a busy
        // machine); the better of the two rounds decides.
        let mut rounds = 0;
        let mut best: Option<Vec<f64>> = None;
        loop {
            let times = self.measure()?;
            rounds += 1;
            let worst_of = |t: &[f64]| t.iter().copied().fold(0.0, f64::max);
            if best.as_ref().is_none_or(|b| worst_of(&times) < worst_of(b)) {
                best = Some(times);
            }
            let times = best.as_deref().unwrap_or_default();
            let worst = worst_of(times);
            self.measured = Some(worst);
            let list = times.iter().map(|t| format!("{:.2}", t * 1e3)).collect::<Vec<_>>().join(", ");
            match self.fit(worst) {
                Fit::Fits => {
                    eprintln!(
                        "gateway: ANAT on {}: start-up replies in {list} ms (the line takes {:.2} ms); reply timeout \
                         {:.2} ms, T = {:.1} ms",
                        self.port,
                        self.line_time * 1e3,
                        self.reply_timeout * 1e3,
                        self.period * 1e3
                    );
                    break;
                }
                _ if rounds < 2 => continue,
                Fit::Raised(t) => {
                    eprintln!(
                        "gateway: ANAT on {}: the start-up frames' replies took {list} ms (the line takes {:.2} ms): \
                         the default reply timeout {:.2} ms is raised to {:.2} ms to fit them with at least {:.1} ms to spare \
                         (T = {:.1} ms, at most 0.9 T); the adapter adds {:.2} ms: {}",
                        self.port,
                        self.line_time * 1e3,
                        self.reply_timeout * 1e3,
                        t * 1e3,
                        LATENCY_MARGIN * 1e3,
                        self.period * 1e3,
                        (worst - self.line_time).max(0.0) * 1e3,
                        latency::how_to_fix(&self.port)
                    );
                    self.reply_timeout = t;
                    break;
                }
                Fit::TooSlow if !tried.low_latency_flag => {
                    tried.low_latency_flag = true;
                    if self.set_low_latency_flag(&mut tried) {
                        (rounds, best) = (1, None); // measure again, once
                        continue;
                    }
                }
                Fit::TooSlow => {}
            }
            let what = self.too_slow(worst, times.len(), &tried.notes);
            return Err(self.trip(0, FaultKind::Other, what));
        }
        self.started = true;
        Ok(())
    }

    /// One round of start-up frames: the reply times of [`PROBES`] good
    /// ones, sent [`TRIES`] at most; none good is a stop.
    fn measure(&mut self) -> Result<Vec<f64>, PlantFault> {
        let mut times = Vec::with_capacity(PROBES);
        let mut tries = 0;
        while times.len() < PROBES && tries < TRIES {
            tries += 1;
            if let Some(t) = self.probe()? {
                times.push(t);
            }
        }
        if times.is_empty() {
            let what = format!(
                "no good reply to {TRIES} start-up frames, each waited for {:.0} ms (is the robot powered and on this \
                 port?)",
                self.probe_timeout() * 1e3
            );
            return Err(self.trip(0, FaultKind::LinkLost, what));
        }
        Ok(times)
    }

    /// A start-up frame's reply is waited for this long, s.
    fn probe_timeout(&self) -> f64 {
        PROBE_TIMEOUT.max(20.0 * self.period)
    }

    /// Does a reply time of `worst` (s) fit the reply timeout, with the margin?
    fn fit(&self, worst: f64) -> Fit {
        // A latency timer that could not be lowered holds a reply up to its
        // value, whatever three frames happened to show.
        let worst = match self.timer.as_ref().filter(|t| t.ms > 1) {
            Some(t) => worst.max(self.line_time + f64::from(t.ms) * 1e-3),
            None => worst,
        };
        let need = worst + LATENCY_MARGIN;
        if need <= self.reply_timeout {
            Fit::Fits
        } else if self.default_timeout && need + self.quiet_gap <= 0.9 * self.period {
            // Half the room the period leaves beyond the need, too: a line
            // slow enough to need a raise jitters more than its start-up
            // shows (a relay 2 ms slow, raised to the need alone, was late
            // on a fifth of its periods).
            let room = 0.9 * self.period - self.quiet_gap;
            Fit::Raised(need.max(0.5 * (need + room)))
        } else {
            Fit::TooSlow
        }
    }

    /// One start-up frame, its reply waited for generously and timed:
    /// Ok(Some(reply time, s)) if it was good. Stops at once if the line
    /// echoes and the launch file does not say so, or the other way round.
    fn probe(&mut self) -> Result<Option<f64>, PlantFault> {
        let n = self.wires.len();
        let cards = nm_anat::CARD_BYTES * n;
        let want = self.rx.len();
        self.frame.copy_from_slice(&self.zero_frame);
        self.decoder.commanded(&vec![0.0; n]);
        // Room for a reply with an echo the launch file does not expect, and more.
        let mut buf = vec![0u8; 2 * (1 + n + cards) + 16];
        let (timeout, gap) = (self.probe_timeout(), self.quiet_gap);
        let o = match self.link.probe(&self.zero_frame, &mut buf, want, timeout, gap) {
            Ok(o) => o,
            Err(e) => return Err(self.lost(e)),
        };
        let got = &buf[..o.got];
        let begins_with_frame = got.starts_with(&self.zero_frame);
        if !self.echo && begins_with_frame && o.got == 1 + n + cards {
            let what = format!(
                "the line echoes: the reply to the first start-up frame began with the frame just sent ({}) and was \
                 {} bytes, {} (1 + n) more than the cards' {cards}: the adapter echoes what the host sends (half-duplex \
                 RS-485); set [plant.serial] echo = true",
                hex(&self.zero_frame),
                o.got,
                1 + n
            );
            return Err(self.trip(0, FaultKind::Other, what));
        }
        if self.echo && !begins_with_frame && o.got == cards {
            let what = format!(
                "[plant.serial] echo = true, but the line does not echo: the reply to the first start-up frame was \
                 {cards} bytes, the cards' alone, without the frame's {} before them ({}); set [plant.serial] echo = \
                 false (or remove the key)",
                1 + n,
                hex(&got[..got.len().min(1 + n)])
            );
            return Err(self.trip(0, FaultKind::Other, what));
        }
        let taken = o.got.min(want);
        self.rx[..taken].copy_from_slice(&got[..taken]);
        let outcome = TransactOutcome { got: taken, extra: o.got > want };
        let rx = if !outcome.complete(want) || o.reply_time.is_none() {
            let hint = (!self.echo && begins_with_frame).then(|| {
                format!(
                    "{} bytes beginning with the frame just sent: does the adapter echo? ([plant.serial] echo = true)",
                    o.got
                )
            });
            Rx::Unusable(hint)
        } else {
            match self.echo_mismatch() {
                Some(why) => Rx::Unusable(Some(why)),
                None => Rx::Reply,
            }
        };
        let good = self.judge(rx, outcome, self.period)?;
        Ok(o.reply_time.filter(|_| good))
    }

    /// A USB adapter whose latency timer is too long for the reply timeout:
    /// set it to 1 ms (sysfs), or else set the low-latency flag, and say so.
    fn lower_timer_if_too_long(&mut self) -> Tried {
        let mut tried = Tried::default();
        let Some(ms) = self.timer.as_ref().map(|t| t.ms) else { return tried };
        if ms <= 1 || self.line_time + f64::from(ms) * 1e-3 + LATENCY_MARGIN <= self.reply_timeout {
            return tried;
        }
        let Some(timer) = self.timer.as_mut() else { return tried };
        match timer.set(1) {
            Ok(()) => {
                let note = format!(
                    "the adapter's latency timer was {ms} ms, longer than the reply timeout allows: set it to 1 ms ({})",
                    timer.file.display()
                );
                eprintln!("gateway: ANAT on {}: {note}", self.port);
                tried.notes.push(note);
            }
            Err(e) => {
                tried.notes.push(format!("the latency timer is {ms} ms and could not be set ({e})"));
                tried.low_latency_flag = true;
                self.set_low_latency_flag(&mut tried);
            }
        }
        tried
    }

    /// Set the port's low-latency flag; true if this changed it (then the
    /// replies are to be measured again). Says what it did.
    fn set_low_latency_flag(&mut self, tried: &mut Tried) -> bool {
        use std::os::fd::AsRawFd;
        match nm_runtime::set_low_latency(self.link.port_mut().as_raw_fd()) {
            Ok(true) => {
                let timer = self.timer.as_mut().and_then(|t| t.reread().ok());
                let now = timer.map_or(String::new(), |ms| format!(": the latency timer is now {ms} ms"));
                let note = format!("set the port's low-latency flag (ASYNC_LOW_LATENCY){now}");
                eprintln!("gateway: ANAT on {}: {note}", self.port);
                tried.notes.push(note);
                true
            }
            Ok(false) => {
                tried.notes.push("the port's low-latency flag (ASYNC_LOW_LATENCY) was set already".into());
                false
            }
            Err(e) => {
                tried.notes.push(format!("the port's low-latency flag could not be set ({e})"));
                false
            }
        }
    }

    /// The stop's message when the replies are too slow for the period.
    fn too_slow(&self, worst: f64, frames: usize, notes: &[String]) -> String {
        let timeout = if self.default_timeout { "default, the line's time + 1.5 ms" } else { "[plant.serial]" };
        let timer = match self.timer.as_ref().filter(|t| t.ms > 1) {
            Some(t) => format!("; the adapter's latency timer is {} ms ({})", t.ms, t.file.display()),
            None => String::new(),
        };
        let tried = if notes.is_empty() { String::new() } else { format!("; the gateway tried: {}", notes.join("; ")) };
        format!(
            "the replies are too slow for the period: the {frames} start-up frames' replies took up to {:.2} ms after \
             the frame (their bytes take {:.2} ms on the line){timer}; the reply timeout is {:.2} ms ({timeout}) and \
             T = {:.1} ms: a reply must be in {:.1} ms before the timeout, at most 0.9 T = {:.2} ms{tried}. Fix: {}",
            worst * 1e3,
            self.line_time * 1e3,
            self.reply_timeout * 1e3,
            self.period * 1e3,
            LATENCY_MARGIN * 1e3,
            0.9 * self.period * 1e3,
            latency::how_to_fix(&self.port)
        )
    }
}

/// What the start-up did about the adapter's latency.
#[derive(Default)]
struct Tried {
    low_latency_flag: bool,
    notes: Vec<String>,
}

/// The port's latency timer, if it is a USB serial adapter with one.
pub(crate) fn timer_of(port: &str) -> Option<LatencyTimer> {
    LatencyTimer::of(port, std::path::Path::new(latency::SYSFS_USB_SERIAL))
}
