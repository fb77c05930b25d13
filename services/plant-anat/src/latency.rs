//! How long the serial adapter holds the bytes it receives
//! (docs/anat-protocol.md, "Latency"). Most USB RS-485 adapters are FTDI
//! chips; their driver (ftdi_sio) hands received bytes on when 62 have
//! come or when its **latency timer** runs out, 16 ms by default — longer
//! than the ANAT's 5 ms period, so every reply would be late. The timer is
//! `/sys/bus/usb-serial/devices/ttyUSBx/latency_timer` (ms, writable by
//! root), and the driver sets it to 1 ms when the port's low-latency flag
//! (`ASYNC_LOW_LATENCY`, `setserial … low_latency`) is set, which the user
//! who has the port open may do.

use std::io;
use std::path::{Path, PathBuf};

/// Where the kernel lists USB serial ports.
pub const SYSFS_USB_SERIAL: &str = "/sys/bus/usb-serial/devices";

/// A USB serial port's latency timer in sysfs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LatencyTimer {
    /// `…/ttyUSBx/latency_timer`.
    pub file: PathBuf,
    /// Its value, ms.
    pub ms: u32,
}

impl LatencyTimer {
    /// The latency timer of the tty `port` (symbolic links such as
    /// /dev/serial/by-id/… followed) under `root` ([`SYSFS_USB_SERIAL`]),
    /// if it has one: a pseudo-terminal, a built-in UART or a CDC-ACM
    /// device has none.
    pub fn of(port: &str, root: &Path) -> Option<Self> {
        let file = root.join(tty_name(port)?).join("latency_timer");
        let ms = read_ms(&file).ok()?;
        Some(Self { file, ms })
    }

    /// Reads the value again.
    pub fn reread(&mut self) -> io::Result<u32> {
        self.ms = read_ms(&self.file)?;
        Ok(self.ms)
    }

    /// Writes `ms` and reads it back (Err: not permitted, or it did not take).
    pub fn set(&mut self, ms: u32) -> io::Result<()> {
        std::fs::write(&self.file, format!("{ms}\n"))
            .map_err(|e| io::Error::new(e.kind(), format!("write {}: {e}", self.file.display())))?;
        if self.reread()? != ms {
            return Err(io::Error::other(format!("{} reads {} after writing {ms}", self.file.display(), self.ms)));
        }
        Ok(())
    }
}

fn read_ms(file: &Path) -> io::Result<u32> {
    let text = std::fs::read_to_string(file)?;
    text.trim().parse().map_err(|_| io::Error::new(io::ErrorKind::InvalidData, format!("{text:?} is not ms")))
}

/// The kernel's name of the tty at `port` (`ttyUSB0`), links followed.
pub fn tty_name(port: &str) -> Option<String> {
    let real = std::fs::canonicalize(port).unwrap_or_else(|_| PathBuf::from(port));
    Some(real.file_name()?.to_str()?.to_string())
}

/// The latency timer's file to name in a message for `port`: its own if it
/// is a ttyUSB, else the pattern.
pub fn timer_file_for(port: &str) -> String {
    match tty_name(port).filter(|n| n.starts_with("ttyUSB")) {
        Some(n) => format!("{SYSFS_USB_SERIAL}/{n}/latency_timer"),
        None => format!("{SYSFS_USB_SERIAL}/ttyUSBx/latency_timer"),
    }
}

/// How to lower the adapter's latency, with the commands, for a message.
pub fn how_to_fix(port: &str) -> String {
    let file = timer_file_for(port);
    format!(
        "a USB serial adapter holds received bytes up to its latency timer (ftdi_sio: 16 ms by default): check it \
         with `cat {file}` and set it to 1 ms with `echo 1 | sudo tee {file}`, or set the port's low-latency flag \
         (ASYNC_LOW_LATENCY: `setserial {port} low_latency`); docs/anat-protocol.md, \"Latency\", has a udev rule \
         that does it at every plug-in"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_usb_ports_timer_is_found_through_links_read_and_set() {
        let root = std::env::temp_dir().join(format!("nm-latency-{}", std::process::id()));
        let dev = root.join("dev");
        let sys = root.join("sys");
        std::fs::create_dir_all(sys.join("ttyUSB7")).unwrap();
        std::fs::create_dir_all(&dev).unwrap();
        std::fs::write(dev.join("ttyUSB7"), "").unwrap();
        let link = dev.join("usb-FTDI_FT232R-if00-port0");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(dev.join("ttyUSB7"), &link).unwrap();
        std::fs::write(sys.join("ttyUSB7/latency_timer"), "16\n").unwrap();
        let mut t = LatencyTimer::of(link.to_str().unwrap(), &sys).expect("the timer through the link");
        assert_eq!((t.ms, t.file.clone()), (16, sys.join("ttyUSB7/latency_timer")));
        t.set(1).unwrap();
        assert_eq!(std::fs::read_to_string(&t.file).unwrap().trim(), "1");
        assert_eq!(t.ms, 1);
        assert!(LatencyTimer::of("/dev/pts/0", &sys).is_none(), "a pty has no latency timer");
        assert_eq!(timer_file_for("/dev/pts/0"), "/sys/bus/usb-serial/devices/ttyUSBx/latency_timer");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
