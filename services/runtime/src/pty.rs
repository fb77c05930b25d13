//! A Linux pseudo-terminal pair in raw mode: the safe face of
//! `posix_openpt`, `grantpt`, `unlockpt`, `ptsname_r` and termios, for the
//! virtual ANAT (`nm-anat-device`), whose host opens the slave like a serial port.

use std::ffi::CStr;
use std::fs::{File, OpenOptions};
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;

/// Both ends of an open pseudo-terminal. Dropping it closes them.
#[derive(Debug)]
pub struct RawPty {
    /// The master side, for the device (read and write it as a `File`).
    pub master: File,
    /// The slave, opened once and set raw: held open, the line stays up while
    /// no host has it open, and a host that opens it finds it already raw.
    pub slave: File,
    /// Path of the slave (e.g. `/dev/pts/7`).
    pub path: PathBuf,
}

fn os_err(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("pty: {what}: {e}"))
}

/// Opens a master (`posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC)`), grants and
/// unlocks it, opens its slave (`O_NOCTTY`, close-on-exec) and sets the slave
/// raw (`cfmakeraw`, `CLOCAL | CREAD`, 115200 baud). Errors name the call that failed.
pub fn open_raw_pty() -> io::Result<RawPty> {
    let master = open_master()?;
    let path = slave_path(&master)?;
    let slave = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY)
        .open(&path)
        .map_err(|e| io::Error::new(e.kind(), format!("pty: open slave {}: {e}", path.display())))?;
    set_raw_115200(&slave)?;
    Ok(RawPty { master: File::from(master), slave, path })
}

/// A new master, granted and unlocked.
fn open_master() -> io::Result<OwnedFd> {
    // SAFETY: posix_openpt takes flags only; the descriptor it returns is
    // checked and owned at once (closed on every error path below by drop).
    let master = unsafe {
        let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
        if m < 0 {
            return Err(os_err("posix_openpt"));
        }
        OwnedFd::from_raw_fd(m)
    };
    // SAFETY: grantpt and unlockpt act on the master we own, open for both calls.
    if unsafe { libc::grantpt(master.as_raw_fd()) } != 0 {
        return Err(os_err("grantpt"));
    }
    // SAFETY: as above.
    if unsafe { libc::unlockpt(master.as_raw_fd()) } != 0 {
        return Err(os_err("unlockpt"));
    }
    Ok(master)
}

/// The slave's path of `master` (`ptsname_r`, the thread-safe form).
fn slave_path(master: &OwnedFd) -> io::Result<PathBuf> {
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: ptsname_r writes at most name.len() bytes, NUL included, into
    // the buffer we own; on success the buffer holds a NUL-terminated string.
    let cpath = unsafe {
        if libc::ptsname_r(master.as_raw_fd(), name.as_mut_ptr(), name.len()) != 0 {
            return Err(os_err("ptsname_r"));
        }
        CStr::from_ptr(name.as_ptr())
    };
    Ok(PathBuf::from(cpath.to_string_lossy().into_owned()))
}

/// Raw mode at 115200 baud on the terminal `tty` (the speed only matters to a
/// real line; a pty transfers at memory speed).
fn set_raw_115200(tty: &File) -> io::Result<()> {
    let fd = tty.as_raw_fd();
    // SAFETY: termios is plain data (all-zero is a valid value, overwritten by
    // tcgetattr); every call gets the descriptor we hold open and a pointer to
    // our own struct.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(os_err("tcgetattr slave"));
        }
        libc::cfmakeraw(&mut t);
        t.c_cflag |= libc::CLOCAL | libc::CREAD;
        if libc::cfsetispeed(&mut t, libc::B115200) != 0 || libc::cfsetospeed(&mut t, libc::B115200) != 0 {
            return Err(os_err("cfsetspeed"));
        }
        if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
            return Err(os_err("tcsetattr slave"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn bytes_cross_a_raw_pty_unchanged() {
        let pty = open_raw_pty().expect("open pty");
        assert!(pty.path.starts_with("/dev/pts"), "{}", pty.path.display());
        // Raw: no echo, no line discipline (a CR or a ^C passes as it is).
        let bytes = [b'=', 0x0d, 0x03, 0x00, 0xff, b'\n'];
        (&pty.master).write_all(&bytes).unwrap();
        let mut got = [0u8; 6];
        (&pty.slave).read_exact(&mut got).unwrap();
        assert_eq!(got, bytes);
        (&pty.slave).write_all(&bytes[..3]).unwrap();
        let mut back = [0u8; 3];
        (&pty.master).read_exact(&mut back).unwrap();
        assert_eq!(back, bytes[..3]);
    }
}
