//! A Linux pseudo-terminal for the virtual ANAT: the device reads and writes
//! the master, the host opens the slave path like a serial port.

use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::PathBuf;
use std::time::Duration;

/// An open pseudo-terminal. The slave is kept open (`slave_keepalive`) and
/// already in raw mode at 115200 baud, so the master never sees EIO while no
/// host has the port open and there is no echo when a host opens it.
/// Dropping the struct closes both ends (the host then sees a hang-up).
#[derive(Debug)]
pub struct Pty {
    /// The master side (the device's end).
    pub master: OwnedFd,
    /// An open fd on the slave, held only to keep the line up.
    pub slave_keepalive: OwnedFd,
    /// Path of the slave (e.g. `/dev/pts/7`), for the host to open.
    pub path: PathBuf,
}

fn os_err(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("pty: {what}: {e}"))
}

impl Pty {
    /// Opens a master (`posix_openpt(O_RDWR | O_NOCTTY)`), grants and
    /// unlocks it, opens its slave and sets it raw (`cfmakeraw`, B115200).
    /// Errors name the call that failed.
    pub fn open() -> io::Result<Self> {
        // SAFETY: plain libc calls; every returned fd is checked and owned at once.
        unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
            if m < 0 {
                return Err(os_err("posix_openpt"));
            }
            let master = OwnedFd::from_raw_fd(m);
            if libc::grantpt(m) != 0 {
                return Err(os_err("grantpt"));
            }
            if libc::unlockpt(m) != 0 {
                return Err(os_err("unlockpt"));
            }
            let mut name = [0 as libc::c_char; 128];
            if libc::ptsname_r(m, name.as_mut_ptr(), name.len()) != 0 {
                return Err(os_err("ptsname_r"));
            }
            let cpath = CStr::from_ptr(name.as_ptr());
            let s = libc::open(
                cpath.as_ptr(),
                libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC,
            );
            if s < 0 {
                return Err(os_err("open slave"));
            }
            let slave = OwnedFd::from_raw_fd(s);
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(s, &mut t) != 0 {
                return Err(os_err("tcgetattr slave"));
            }
            libc::cfmakeraw(&mut t);
            t.c_cflag |= libc::CLOCAL | libc::CREAD;
            if libc::cfsetispeed(&mut t, libc::B115200) != 0
                || libc::cfsetospeed(&mut t, libc::B115200) != 0
            {
                return Err(os_err("cfsetspeed"));
            }
            if libc::tcsetattr(s, libc::TCSANOW, &t) != 0 {
                return Err(os_err("tcsetattr slave"));
            }
            let path = PathBuf::from(cpath.to_string_lossy().into_owned());
            Ok(Self {
                master,
                slave_keepalive: slave,
                path,
            })
        }
    }

    /// Reads what the master has within `timeout` (poll(2) then one read):
    /// `Ok(0)` if nothing arrived in time (or the poll was interrupted).
    pub fn read_available(&self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let fd = self.master.as_raw_fd();
        let mut p = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = timeout.as_millis().min(i32::MAX as u128) as libc::c_int;
        // SAFETY: one valid pollfd; buf is valid for buf.len() bytes.
        let r = unsafe { libc::poll(&mut p, 1, ms) };
        if r < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted {
                Ok(0)
            } else {
                Err(os_err("poll master"))
            };
        }
        if r == 0 {
            return Ok(0);
        }
        let k = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
        if k < 0 {
            return Err(os_err("read master"));
        }
        Ok(k as usize)
    }

    /// Writes all of `bytes` to the master.
    pub fn write_all(&self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            // SAFETY: bytes is valid for bytes.len() bytes.
            let k =
                unsafe { libc::write(self.master.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
            if k < 0 {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(os_err("write master"));
            }
            bytes = &bytes[k as usize..];
        }
        Ok(())
    }
}
