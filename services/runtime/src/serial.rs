//! The low-latency flag of a serial port: `ASYNC_LOW_LATENCY` through
//! `TIOCGSERIAL` / `TIOCSSERIAL`, the safe face of the two ioctls. A USB
//! serial driver that honours it (ftdi_sio sets its latency timer to 1 ms)
//! then hands received bytes on within about a millisecond instead of at its
//! latency timer (16 ms by default), which an RS-485 link with a 5 ms period
//! needs. The flag is one of the serial flags an unprivileged user may
//! change on a port they have open (`ASYNC_USR_MASK`).

use std::io;
use std::os::fd::RawFd;

/// `ASYNC_LOW_LATENCY` (`1 << ASYNCB_LOW_LATENCY`, include/uapi/linux/tty_flags.h).
const ASYNC_LOW_LATENCY: libc::c_int = 1 << 13;

/// `struct serial_struct` of include/uapi/linux/serial.h, field for field.
#[repr(C)]
struct SerialStruct {
    kind: libc::c_int,
    line: libc::c_int,
    port: libc::c_uint,
    irq: libc::c_int,
    flags: libc::c_int,
    xmit_fifo_size: libc::c_int,
    custom_divisor: libc::c_int,
    baud_base: libc::c_int,
    close_delay: libc::c_ushort,
    io_type: libc::c_char,
    reserved_char: [libc::c_char; 1],
    hub6: libc::c_int,
    closing_wait: libc::c_ushort,
    closing_wait2: libc::c_ushort,
    iomem_base: *mut libc::c_uchar,
    iomem_reg_shift: libc::c_ushort,
    port_high: libc::c_uint,
    iomap_base: libc::c_ulong,
}

// The kernel copies sizeof(struct serial_struct) in and out: 72 bytes on LP64.
#[cfg(target_pointer_width = "64")]
const _: () = assert!(std::mem::size_of::<SerialStruct>() == 72);

fn ioctl_err(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("{what}: {e}"))
}

/// Whether the serial port `fd` has `ASYNC_LOW_LATENCY` set. Err: the tty
/// has no serial settings (ENOTTY: a pseudo-terminal, a CDC-ACM modem), or
/// `fd` is not open (EBADF). The descriptor is raw (as
/// [`crate::wait_readable_until`]'s) because the serialport crate's ports
/// expose no other: a wrong one is an error, never unsound.
pub fn low_latency(fd: RawFd) -> io::Result<bool> {
    Ok(get_serial(fd)?.flags & ASYNC_LOW_LATENCY != 0)
}

/// Sets `ASYNC_LOW_LATENCY` on the serial port `fd`: Ok(true) if this call
/// set it, Ok(false) if it was set already. Err: the tty has no serial
/// settings (ENOTTY) or the driver refused (EPERM, EINVAL); the message
/// names the ioctl.
pub fn set_low_latency(fd: RawFd) -> io::Result<bool> {
    let mut s = get_serial(fd)?;
    if s.flags & ASYNC_LOW_LATENCY != 0 {
        return Ok(false);
    }
    s.flags |= ASYNC_LOW_LATENCY;
    // SAFETY: TIOCSSERIAL reads one struct serial_struct from the pointer;
    // `s` is one, laid out as the kernel's (repr(C), size checked above),
    // filled by TIOCGSERIAL on the same descriptor (a descriptor that is not
    // open, or not a serial port, only makes the call fail).
    if unsafe { libc::ioctl(fd, libc::TIOCSSERIAL, &s as *const SerialStruct) } != 0 {
        return Err(ioctl_err("TIOCSSERIAL (set ASYNC_LOW_LATENCY)"));
    }
    Ok(true)
}

fn get_serial(fd: RawFd) -> io::Result<SerialStruct> {
    // SAFETY: SerialStruct is plain data (integers and a pointer the kernel
    // only fills in): all-zero is a valid value.
    let mut s: SerialStruct = unsafe { std::mem::zeroed() };
    // SAFETY: TIOCGSERIAL writes one struct serial_struct through the
    // pointer, which points at our own, of the kernel's layout and size; a
    // descriptor that is not open or not a serial port only makes it fail.
    if unsafe { libc::ioctl(fd, libc::TIOCGSERIAL, &mut s as *mut SerialStruct) } != 0 {
        return Err(ioctl_err("TIOCGSERIAL"));
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::fd::AsRawFd;

    #[test]
    fn a_pseudo_terminal_has_no_serial_settings() {
        let pty = crate::open_raw_pty().expect("open pty");
        let e = set_low_latency(pty.slave.as_raw_fd()).unwrap_err();
        assert!(e.to_string().starts_with("TIOCGSERIAL") && e.to_string().contains("os error 25"), "ENOTTY: {e}");
        assert!(low_latency(pty.slave.as_raw_fd()).is_err());
        assert!(set_low_latency(-1).is_err(), "EBADF");
    }
}
