//! A Linux pseudo-terminal for the virtual ANAT: the device reads and writes
//! the master, the host opens the slave path like a serial port. The OS calls
//! are `nm_runtime`'s (`open_raw_pty`, `wait_readable`).

use std::fs::File;
use std::io::{self, Read, Write};
use std::os::fd::AsFd;
use std::path::PathBuf;
use std::time::Duration;

/// An open pseudo-terminal. The slave is kept open (`slave_keepalive`) and
/// already in raw mode at 115200 baud, so the master never sees EIO while no
/// host has the port open and there is no echo when a host opens it.
/// Dropping the struct closes both ends (the host then sees a hang-up).
#[derive(Debug)]
pub struct Pty {
    /// The master side (the device's end).
    pub master: File,
    /// An open fd on the slave, held only to keep the line up.
    pub slave_keepalive: File,
    /// Path of the slave (e.g. `/dev/pts/7`), for the host to open.
    pub path: PathBuf,
}

fn err(what: &str, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("pty: {what}: {e}"))
}

impl Pty {
    /// Opens a master (`posix_openpt(O_RDWR | O_NOCTTY)`), grants and
    /// unlocks it, opens its slave and sets it raw (`cfmakeraw`, B115200).
    /// Errors name the call that failed.
    pub fn open() -> io::Result<Self> {
        let p = nm_runtime::open_raw_pty()?;
        Ok(Self { master: p.master, slave_keepalive: p.slave, path: p.path })
    }

    /// Reads what the master has within `timeout` (poll(2) then one read):
    /// `Ok(0)` if nothing arrived in time (or the poll was interrupted).
    pub fn read_available(&self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        match nm_runtime::wait_readable(self.master.as_fd(), timeout) {
            Ok(true) => {}
            Ok(false) => return Ok(0),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => return Ok(0),
            Err(e) => return Err(err("poll master", e)),
        }
        (&self.master).read(buf).map_err(|e| err("read master", e))
    }

    /// Writes all of `bytes` to the master (a write a signal interrupts is retried).
    pub fn write_all(&self, bytes: &[u8]) -> io::Result<()> {
        (&self.master).write_all(bytes).map_err(|e| err("write master", e))
    }
}
