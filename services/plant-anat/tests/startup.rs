//! The start-up frames check the line (docs/anat-protocol.md, "Start-up"):
//! an echo the launch file does not expect, or expects and does not come,
//! stops the plant at its first reading with a message naming the key; the
//! echo on both sides runs with no bad period; a line slower than the period
//! allows (a relay delaying every byte) is measured and reported with the
//! fix, or fitted into a raised reply timeout — never left to the safety
//! stop on bad periods.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use nm_anat_device::{Relay, RelayConfig};
use nm_config::Launch;
use nm_plant::{Plant, Readings};
use nm_plant_anat::AnatPlant;

/// launch/anat_serial.toml with each `(from, to)` of `edits` made.
fn anat_serial(edits: &[(&str, &str)]) -> Launch {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/anat_serial.toml");
    let mut text = std::fs::read_to_string(&path).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "no {from:?} in anat_serial.toml");
        text = text.replace(from, to);
    }
    // The safety stop after 200 ms of bad periods, not 25: what these tests
    // count is bad periods, and a stall of the VM's (10-30 ms seen) would
    // stop the plant before they were counted. The stop itself is
    // tests/system_anat.rs's.
    text = text.replace("max_bad_periods = 5 ", &format!("max_bad_periods = {TEST_BAD_STOP} "));
    let dir = path.parent().unwrap().to_path_buf();
    let load = move |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        Ok((std::fs::read_to_string(dir.join(rel)).unwrap(), rel.to_string()))
    };
    Launch::parse(&text, "anat_serial.toml", &load).unwrap()
}

/// One device and plant at a time: their timing is what is tested, and
/// the machine has two CPUs.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// Bad replies a joint may have in a few hundred periods on a quiet machine
/// (seen: up to 3 in 400 straight to the device, 9 in 200 through the
/// relay's threads). An echo read back wrong, or a reply timeout the line
/// does not meet, makes every period bad.
const SCHEDULER_BAD: u32 = 20;

/// The consecutive bad periods that stop the plant in these tests (see [`anat_serial`]).
const TEST_BAD_STOP: u32 = 40;

/// Runs `periods` periods ([`run_periods`]) and checks every joint's bad
/// replies over them: at most [`SCHEDULER_BAD`] when the hypervisor left the
/// machine quiet, at most half the periods when it did not (its stalls of
/// 10-30 ms each spoil a few periods; what these tests are for spoils them all).
fn run_and_check_bad(what: &str, host: &Launch, plant: &mut AnatPlant, periods: usize) {
    let steal = nm_testkit::steal::Steal::start();
    let bad = run_periods(host, plant, periods);
    let bound = if steal.quiet() { SCHEDULER_BAD } else { periods as u32 / 2 };
    println!("{what}: bad replies per joint over {periods} periods {bad:?} (bound {bound}; {})", steal.summary());
    assert!(
        bad.iter().all(|&b| b <= bound),
        "{what}: bad replies per joint over {periods} periods {bad:?} > {bound} ({})",
        steal.summary()
    );
}

/// The relays stand for an adapter, which is hardware: SCHED_FIFO where
/// permitted (as the system test's; at normal priority on this shared VM
/// their replies came late on a fifth of the periods, and the tests failed
/// 2-4 of 7 runs of the file).
const RELAY_PRIORITY: i32 = 20;

const HOST_ECHO: (&str, &str) = ("max_bad_periods = 5 ", "echo = true\nmax_bad_periods = 5 ");
const DEVICE_ECHO: (&str, &str) = ("line_rate = true ", "echo = true\nline_rate = true ");

/// The virtual device of `launch` in a thread; stopped on drop.
struct Device {
    tty: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Device {
    fn start(launch: &Launch) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (tty, thread) = nm_anat_device::spawn_in_thread(launch, stop.clone()).unwrap();
        Self { tty, stop, thread: Some(thread) }
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

/// The plant's first reading (its start-up frames) on `tty`: its error's message, if any.
fn first_read(host: &Launch, tty: &str) -> (AnatPlant, Result<(), String>) {
    let mut plant = AnatPlant::open(host, Some(tty)).unwrap();
    let mut r = Readings::new(plant.joints());
    let res = plant.read(&mut r).map_err(|f| f.message);
    (plant, res)
}

/// `periods` periods of gravity-holding torque at the plant's pace: bad replies per joint.
fn run_periods(host: &Launch, plant: &mut AnatPlant, periods: usize) -> Vec<u32> {
    use nm_dynamics::Dynamics;
    let n = plant.joints();
    let mut g = vec![0.0; n];
    host.robot().chain().unwrap().gravity(&host.q0(), &mut g);
    let mut r = Readings::new(n);
    let period = Duration::from_secs_f64(plant.period());
    for k in 0..periods {
        let t0 = std::time::Instant::now();
        plant.write(&g).unwrap_or_else(|f| panic!("period {k}: {}", f.message));
        plant.read(&mut r).unwrap();
        if let Some(rest) = period.checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    r.bad.clone()
}

#[test]
fn the_echo_on_both_sides_runs_with_no_bad_period() {
    let _one = one_at_a_time();
    let launch = anat_serial(&[HOST_ECHO, DEVICE_ECHO]);
    let device = Device::start(&launch);
    let (mut plant, first) = first_read(&launch, &device.tty);
    first.unwrap();
    run_and_check_bad("the echo on both sides", &launch, &mut plant, 400);
}

#[test]
fn an_echo_the_launch_file_does_not_expect_stops_the_first_reading_naming_the_key() {
    let _one = one_at_a_time();
    let device = Device::start(&anat_serial(&[DEVICE_ECHO]));
    let (_plant, first) = first_read(&anat_serial(&[]), &device.tty);
    let e = first.expect_err("an echo not configured must stop the start-up");
    println!("{e}");
    assert!(e.contains("the line echoes"), "{e}");
    assert!(e.contains("began with the frame just sent (3D 80 80 80 80 80)"), "{e}");
    assert!(e.contains("was 31 bytes, 6 (1 + n) more than the cards' 25"), "{e}");
    assert!(e.contains("set [plant.serial] echo = true"), "{e}");
    assert!(e.contains("motors stopped"), "{e}");
}

#[test]
fn an_echo_the_line_does_not_give_stops_the_first_reading_naming_the_key() {
    let _one = one_at_a_time();
    let device = Device::start(&anat_serial(&[]));
    let (_plant, first) = first_read(&anat_serial(&[HOST_ECHO]), &device.tty);
    let e = first.expect_err("an echo configured but absent must stop the start-up");
    println!("{e}");
    assert!(e.contains("[plant.serial] echo = true, but the line does not echo"), "{e}");
    assert!(e.contains("was 25 bytes, the cards' alone"), "{e}");
    assert!(e.contains("set [plant.serial] echo = false"), "{e}");
}

/// The adapter's echo, made by a relay (the device does not echo): the
/// same detection, and a run when the launch file says so.
#[test]
fn an_adapters_echo_through_a_relay_is_detected_and_read_back() {
    let _one = one_at_a_time();
    let device = Device::start(&anat_serial(&[]));
    let cfg = RelayConfig { echo: true, rt_priority: RELAY_PRIORITY, ..Default::default() };
    let relay = Relay::start(&device.tty, cfg).unwrap();
    let path = relay.path.display().to_string();
    let (plant, first) = first_read(&anat_serial(&[]), &path);
    let e = first.expect_err("the relay's echo, not configured");
    assert!(e.contains("the line echoes") && e.contains("set [plant.serial] echo = true"), "{e}");
    drop(plant);
    let host = anat_serial(&[HOST_ECHO]);
    let (mut plant, first) = first_read(&host, &path);
    first.unwrap();
    run_and_check_bad("the relay's echo read back", &host, &mut plant, 200);
}

/// A relay delaying every byte from the device by `to_host`: the plant
/// after its first reading, that reading's outcome, and what it runs on.
fn over_a_slow_line(to_host: Duration) -> (AnatPlant, Result<(), String>, Launch, Relay, Device) {
    over_a_slow_line_with(to_host, &[])
}

/// [`over_a_slow_line`] with the launch file edited.
fn over_a_slow_line_with(
    to_host: Duration,
    edits: &[(&str, &str)],
) -> (AnatPlant, Result<(), String>, Launch, Relay, Device) {
    let launch = anat_serial(edits);
    let device = Device::start(&launch);
    let relay =
        Relay::start(&device.tty, RelayConfig { to_host, rt_priority: RELAY_PRIORITY, ..Default::default() }).unwrap();
    let (plant, first) = first_read(&launch, &relay.path.display().to_string());
    (plant, first, launch, relay, device)
}

#[test]
fn a_line_too_slow_for_the_period_stops_at_start_up_with_the_figures_and_the_fix() {
    let _one = one_at_a_time();
    // 2.7 ms of line time + 2 ms: past 0.9 T = 4.5 ms.
    let steal = nm_testkit::steal::Steal::start();
    let (_plant, first, ..) = over_a_slow_line(Duration::from_millis(2));
    let e = first.expect_err("replies 4.7 ms after the frame cannot fit T = 5 ms");
    println!("{e}");
    assert!(e.contains("the replies are too slow for the period"), "{e}");
    let took: f64 = e
        .split("replies took up to ")
        .nth(1)
        .and_then(|s| s.split(" ms").next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no measured reply time in {e}"));
    // A stall of the VM's during the start-up frames is measured too.
    let most = if steal.quiet() { 6.0 } else { 40.0 };
    assert!(
        (4.6..most).contains(&took),
        "measured {took} ms for 2.7 ms of line and 2 ms of relay ({})",
        steal.summary()
    );
    assert!(e.contains("the reply timeout is 4.19 ms") && e.contains("T = 5.0 ms"), "{e}");
    assert!(e.contains("latency_timer") && e.contains("echo 1 | sudo tee"), "{e}");
    assert!(e.contains("ASYNC_LOW_LATENCY") && e.contains("low_latency"), "{e}");
    assert!(e.contains("the port's low-latency flag could not be set"), "what the gateway tried: {e}");
    assert!(!e.contains("consecutive bad periods"), "{e}");
}

#[test]
fn a_line_a_little_slow_gets_a_raised_reply_timeout_or_the_latency_message() {
    let _one = one_at_a_time();
    let (mut plant, first, launch, _relay, _device) = over_a_slow_line(Duration::from_micros(1000));
    match first {
        Ok(()) => {
            run_and_check_bad("the timeout fitted to a relay + 1 ms", &launch, &mut plant, 400);
        }
        Err(e) => {
            println!("{e}");
            assert!(e.contains("the replies are too slow for the period") && e.contains("latency_timer"), "{e}");
        }
    }
}

#[test]
fn a_default_reply_timeout_is_raised_to_fit_a_slower_line_when_the_period_has_room() {
    let _one = one_at_a_time();
    // T = 10 ms: 0.9 T = 9 ms leaves room for replies 4.7 ms after the frame.
    let slow_period = [("period = 0.005 ", "period = 0.01 ")];
    let (mut plant, first, launch, _relay, _device) = over_a_slow_line_with(Duration::from_millis(2), &slow_period);
    first.unwrap();
    let (measured, timeout) = (plant.measured_reply_time().unwrap(), plant.reply_timeout());
    println!("measured {:.2} ms, reply timeout raised to {:.2} ms", measured * 1e3, timeout * 1e3);
    assert!(measured > 4.6e-3, "2.7 ms of line and 2 ms of relay measured as {measured} s");
    assert!(
        timeout >= measured + 0.5e-3 && timeout <= 0.9 * 0.01,
        "raised past the measured time + 0.5 ms, within 0.9 T: {timeout}"
    );
    run_and_check_bad("the raised timeout", &launch, &mut plant, 200);
    drop(plant);
    // A reply timeout the launch file gives is the user's: not raised.
    let own = [slow_period[0], ("max_bad_periods = 5 ", "reply_timeout = 0.0042\nmax_bad_periods = 5 ")];
    let (_plant, first, ..) = over_a_slow_line_with(Duration::from_millis(2), &own);
    let e = first.expect_err("a reply timeout of the launch file's that the line does not meet");
    assert!(e.contains("the replies are too slow for the period") && e.contains("4.20 ms ([plant.serial])"), "{e}");
}

/// The safety stop itself: with the cards' replies gone (the relay drops
/// them, as a cable pulled behind the adapter would), the plant stops at
/// the launch file's consecutive bad periods, not before and not after,
/// naming them; the fault is latched. Every muted period is bad whatever
/// the machine does, so the count is exact (less only by periods already
/// bad just before the replies went).
#[test]
fn replies_gone_stop_the_plant_after_the_launch_files_consecutive_bad_periods() {
    let _one = one_at_a_time();
    let (mut plant, first, launch, relay, _device) = over_a_slow_line(Duration::ZERO);
    first.unwrap();
    run_periods(&launch, &mut plant, 20);
    // The bad replies of the last few periods before the mute: a VM stall there
    // starts the count early.
    let mut r = Readings::new(plant.joints());
    let g = vec![0.0; plant.joints()];
    let mut before = Vec::new();
    for _ in 0..TEST_BAD_STOP {
        plant.write(&g).unwrap();
        plant.read(&mut r).unwrap();
        before.push(r.fresh[0]);
    }
    let already = before.iter().rev().take_while(|&&fresh| !fresh).count() as u32;
    relay.mute_replies(true);
    let mut writes = 0;
    let fault = loop {
        writes += 1;
        match plant.write(&g) {
            Ok(()) => plant.read(&mut r).unwrap(),
            Err(f) => break f,
        }
        assert!(writes <= 2 * TEST_BAD_STOP, "no stop after {writes} periods with no reply");
    };
    println!("stopped after {writes} muted periods ({already} bad before): {}", fault.message);
    assert!(
        writes <= TEST_BAD_STOP && writes + already >= TEST_BAD_STOP,
        "stopped after {writes} periods with no reply ({already} bad just before), not {TEST_BAD_STOP}"
    );
    assert_eq!(fault.kind, nm_plant::FaultKind::BadPeriods, "{}", fault.message);
    assert!(fault.message.contains(&format!("{} consecutive bad periods", writes + already)), "{}", fault.message);
    assert!(fault.message.contains("motors stopped (zero PWM sent)"), "{}", fault.message);
    let again = plant.write(&g).expect_err("a write after the stop");
    assert_eq!(again.kind, nm_plant::FaultKind::BadPeriods, "the first fault is latched: {}", again.message);
}
