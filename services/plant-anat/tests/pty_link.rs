//! The host link against a virtual ANAT on a pseudo-terminal: the device
//! thread reads frames from the master; the host opens the slave with
//! serialport. Positions follow the model; then the device vanishes.

// The fixtures of nm-anat's own tests: the same model and wires.
#[path = "../../anat/tests/common/mod.rs"]
mod common;
use common::*;
use nm_anat::*;
use nm_anat_device::Pty;
use nm_plant_anat::link::{open_serial, Link, Port};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

const BAUD: u32 = 115_200;
const REPLY_TIMEOUT: f64 = 0.1;

fn run_device(pty: Pty, mut dev: VirtualAnat<DoubleIntegrators>, stop: Arc<AtomicBool>) -> (InjectedCounts, u64) {
    let mut framer = Framer::new(5);
    let (mut buf, mut reply) = ([0u8; 256], Vec::with_capacity(32));
    while !stop.load(Ordering::Relaxed) {
        let k = match pty.read_available(&mut buf, Duration::from_millis(10)) {
            Ok(0) => {
                framer.reset(); // idle gap: drop a partial frame
                continue;
            }
            Ok(k) => k,
            Err(_) => break,
        };
        framer.push(&buf[..k], |fr| match dev.on_frame(fr, &mut reply) {
            FrameAction::Reply => pty.write_all(&reply).expect("device write"),
            FrameAction::ReplyAfter(s) => {
                thread::sleep(Duration::from_secs_f64(s));
                pty.write_all(&reply).expect("device write");
            }
            FrameAction::NoReply | FrameAction::Ignored => {}
        });
    }
    (dev.injected(), dev.frames())
    // `pty` (master and slave keep-alive) is dropped here: the device is gone.
}

#[test]
fn transactions_over_a_pty_then_device_loss() {
    let pty = Pty::open().expect("open pty");
    let path = pty.path.to_string_lossy().into_owned();
    let faults = FaultConfig {
        schedule: vec![(30, Fault::Drop), (60, Fault::StartByte), (150, Fault::Drop), (160, Fault::StartByte)],
        ..Default::default()
    };
    let dev = device(faults);
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let device = thread::spawn(move || run_device(pty, dev, s2));

    let port = open_serial(&path, BAUD, Duration::from_millis(100)).expect("open slave with serialport");
    let mut link = Link::new(port);
    let gap = Link::<serialport::TTYPort>::default_quiet_gap(BAUD);
    let wires = anat_wires();
    let mut dec = ReplyDecoder::new(wires.clone(), DecoderConfig::default(), T).unwrap();
    let (mut cmd, mut reply) = ([0u8; 6], [0u8; 25]);
    let (mut short, mut extra) = (0, 0);

    let torque = [50.0, 2.0, 4.0, 0.5, 0.3];
    let mut accel = [0.0; 5];
    for k in 0..200usize {
        let u = if k < 100 { [0.0; 5] } else { torque };
        encode_command(&wires, &u, &mut cmd).unwrap();
        for j in 0..5 {
            accel[j] = decode_pwm(&wires[j], cmd[1 + j]) / MASS[j];
        }
        let o = link.transact(&cmd, &mut reply, REPLY_TIMEOUT, gap).expect("transact");
        dec.commanded(&u);
        let po = if o.extra {
            extra += 1;
            dec.record_wrong_length(o.got + 1, T)
        } else {
            short += (o.got < 25) as u32;
            dec.decode(&reply[..o.got], T)
        };
        if !po.is_good() {
            continue;
        }
        // The reply to frame k is the state after k + 1 periods.
        let t = if k < 100 { 0.0 } else { (k - 99) as f64 * T };
        for j in 0..5 {
            let q = Q0[j] + 0.5 * accel[j] * t * t;
            let e = q - dec.q()[j];
            assert!(e > -1e-9 && e <= wires[j].resolution + 1e-9, "frame {k} joint {}: {} vs {q}", j + 1, dec.q()[j]);
        }
    }
    // Velocity from the SVF: v = a t, lagging by about a · 2ζ/ω.
    let t = 100.0 * T;
    for (j, a) in accel.iter().enumerate() {
        let v = a * t;
        assert!(dec.dq()[j] > 0.95 * v && dec.dq()[j] < v, "joint {}: dq {} vs {v}", j + 1, dec.dq()[j]);
    }
    assert_eq!((short, extra), (2, 2), "two drops (timeouts) and two stray start bytes");
    assert_eq!(dec.bad_periods(), 4);

    stop.store(true, Ordering::Relaxed);
    let (injected, frames) = device.join().expect("device thread");
    assert_eq!(frames, 200);
    assert_eq!((injected.drop, injected.start_byte), (2, 2));

    // The device is gone (master closed). What does the host see?
    for attempt in 1..=2 {
        let t0 = Instant::now();
        let r = link.transact(&cmd, &mut reply, REPLY_TIMEOUT, gap);
        let dt = t0.elapsed();
        match &r {
            Err(e) => eprintln!(
                "device lost, attempt {attempt}: Err({:?}, os {:?}: {e}) after {dt:?}",
                e.kind(),
                e.raw_os_error()
            ),
            Ok(o) => eprintln!("device lost, attempt {attempt}: Ok({o:?}) after {dt:?}"),
        }
        assert!(r.as_ref().map_or(true, |o| o.got < 25), "a reply from a closed device");
        assert!(dt < Duration::from_secs(2));
    }
    // Each step on its own.
    let p = link.port_mut();
    eprintln!("  discard_input: {:?}", p.discard_input());
    eprintln!("  write_all:     {:?}", Port::write_all(p, &cmd));
    let t0 = Instant::now();
    let r = p.read_until(&mut reply, Instant::now() + Duration::from_secs_f64(REPLY_TIMEOUT));
    eprintln!("  read_until:    {r:?} after {:?}", t0.elapsed());
}
