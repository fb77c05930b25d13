//! Host transport: one command/reply transaction per period over a [`Port`]
//! (a serial port: an RS-485 adapter, or the slave of the virtual ANAT's
//! pseudo-terminal, `nm-anat-device`).

use nm_anat::line_time;
use serialport::{ClearBuffer, DataBits, FlowControl, Parity, SerialPort, StopBits, TTYPort};
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

/// A byte port the link can drive.
pub trait Port {
    /// Writes all of `b`.
    fn write_all(&mut self, b: &[u8]) -> io::Result<()>;
    /// Reads up to `buf.len()` bytes, returning what arrived by `deadline`
    /// (a timeout is a short count, not an error; a hang-up is an error).
    fn read_until(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize>;
    /// Discards input received but not read.
    fn discard_input(&mut self) -> io::Result<()>;
}

/// Opens `path` as 8N1 without flow control at `baud` (exclusive access,
/// as serialport does by default); errors name the path.
pub fn open_serial(path: &str, baud: u32, timeout: Duration) -> io::Result<TTYPort> {
    serialport::new(path, baud)
        .data_bits(DataBits::Eight)
        .parity(Parity::None)
        .stop_bits(StopBits::One)
        .flow_control(FlowControl::None)
        .timeout(timeout)
        .open_native()
        .map_err(|e| io::Error::new(io::Error::from(e.clone()).kind(), format!("serial port {path}: {e}")))
}

impl Port for TTYPort {
    fn write_all(&mut self, b: &[u8]) -> io::Result<()> {
        Write::write_all(self, b)
    }

    /// At or past the deadline it still takes what is already in, once: a
    /// reply that came in time to a process that was not running at its
    /// deadline (a busy machine) is in time.
    fn read_until(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let mut got = 0;
        while got < buf.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            self.set_timeout(left).map_err(io::Error::from)?;
            match self.read(&mut buf[got..]) {
                Ok(0) => return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "serial port hung up (read 0)")),
                Ok(k) => got += k,
                Err(e) if e.kind() == io::ErrorKind::TimedOut => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
            if left.is_zero() {
                break;
            }
        }
        Ok(got)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.clear(ClearBuffer::Input).map_err(io::Error::from)
    }
}

/// Result of one transaction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TransactOutcome {
    /// Reply bytes received by the reply timeout (≤ the reply buffer length).
    pub got: usize,
    /// More bytes arrived within the quiet gap after a full reply: the reply
    /// had the wrong length (e.g. a stray byte) and must not be decoded.
    pub extra: bool,
}

impl TransactOutcome {
    /// A complete reply of exactly the expected length.
    pub fn complete(&self, expected: usize) -> bool {
        self.got == expected && !self.extra
    }
}

/// Result of one [`Link::probe`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeOutcome {
    /// Bytes received (up to the buffer's length).
    pub got: usize,
    /// Seconds from the write to the arrival of the `want`-th byte (None: fewer came by the timeout).
    pub reply_time: Option<f64>,
}

/// The host end of the link over port `P`.
#[derive(Debug)]
pub struct Link<P: Port> {
    port: P,
}

impl<P: Port> Link<P> {
    /// A link over `port`.
    pub fn new(port: P) -> Self {
        Self { port }
    }

    /// Default quiet gap: 2 byte times at `baud` (8N1), seconds.
    pub fn default_quiet_gap(baud: u32) -> f64 {
        line_time(2, baud)
    }

    /// The port.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// One transaction: discards stale input, writes `cmd`, reads up to
    /// `reply.len()` bytes within `reply_timeout` (s) of the write, then, if
    /// the reply is complete, waits `quiet_gap` (s) for extra bytes. A
    /// timeout is a short `got`, not an error; an error from the port (EIO,
    /// hang-up: the device is gone) is returned as `Err`, its message naming
    /// the step (discard input, write frame, read reply, quiet gap). Negative
    /// or NaN times count as 0.
    pub fn transact(
        &mut self,
        cmd: &[u8],
        reply: &mut [u8],
        reply_timeout: f64,
        quiet_gap: f64,
    ) -> io::Result<TransactOutcome> {
        let secs = |s: f64| Duration::from_secs_f64(if s > 0.0 { s.min(1e6) } else { 0.0 });
        let ctx = |what: &'static str| move |e: io::Error| io::Error::new(e.kind(), format!("ANAT link: {what}: {e}"));
        self.port.discard_input().map_err(ctx("discard input"))?;
        self.port.write_all(cmd).map_err(ctx("write frame"))?;
        let got = self.port.read_until(reply, Instant::now() + secs(reply_timeout)).map_err(ctx("read reply"))?;
        let mut extra = false;
        if got == reply.len() {
            let mut scratch = [0u8; 1];
            extra = self.port.read_until(&mut scratch, Instant::now() + secs(quiet_gap)).map_err(ctx("quiet gap"))? > 0;
        }
        Ok(TransactOutcome { got, extra })
    }

    /// A measured transaction, for the start-up frames: discards stale
    /// input, writes `cmd`, reads until `want` bytes are in or `timeout` (s)
    /// has passed, timing the `want`-th byte, then goes on reading, into the
    /// rest of `buf`, as long as more bytes come within `quiet_gap` (s) of
    /// each other — so a reply longer than expected (an echo the host does
    /// not expect, a stray byte) is seen whole. Errors as [`Link::transact`].
    pub fn probe(
        &mut self,
        cmd: &[u8],
        buf: &mut [u8],
        want: usize,
        timeout: f64,
        quiet_gap: f64,
    ) -> io::Result<ProbeOutcome> {
        let secs = |s: f64| Duration::from_secs_f64(if s > 0.0 { s.min(1e6) } else { 0.0 });
        let ctx = |what: &'static str| move |e: io::Error| io::Error::new(e.kind(), format!("ANAT link: {what}: {e}"));
        let want = want.min(buf.len());
        self.port.discard_input().map_err(ctx("discard input"))?;
        self.port.write_all(cmd).map_err(ctx("write frame"))?;
        let sent = Instant::now();
        let mut got = self.port.read_until(&mut buf[..want], sent + secs(timeout)).map_err(ctx("read reply"))?;
        let reply_time = (got == want).then(|| sent.elapsed().as_secs_f64());
        if got == want {
            while got < buf.len() {
                let k = self
                    .port
                    .read_until(&mut buf[got..], Instant::now() + secs(quiet_gap))
                    .map_err(ctx("quiet gap"))?;
                if k == 0 {
                    break;
                }
                got += k;
            }
        }
        Ok(ProbeOutcome { got, reply_time })
    }
}
