//! The outside plant passes the plant conformance suite (nm-plant), in
//! lockstep and in realtime, against a plant in another thread that speaks
//! the protocol of docs/external-plant.md: each joint a unit double
//! integrator. Broken, the outside plant falls silent (its thread stops
//! without a word, as a killed process does).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ipc_types::plant::{reading_flags, torque_flags};
use ipc_types::{Mesh, PlantReading};
use nm_config::{ClockMode, Launch};
use nm_plant::conformance::{check, Subject};
use nm_plant::Plant;
use nm_plant_external::ExternalPlant;

/// The 2-DOF launch file on an outside plant.
fn launch(clock: ClockMode) -> Launch {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch");
    let text = std::fs::read_to_string(dir.join("two_dof.toml")).unwrap() + "\n[plant]\nbackend = \"external\"\n";
    let load = |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        Ok((std::fs::read_to_string(dir.join(rel)).unwrap(), rel.to_string()))
    };
    let mut l = Launch::parse(&text, "two_dof.toml", &load).unwrap();
    l.run.clock = clock;
    l.run.watchdog = 0.3;
    l.plant.external = Some(nm_config::ExternalSection { startup_timeout: 5.0, ..Default::default() });
    l
}

/// A plant in a thread: `seq`, the state, and the protocol's two clocks.
fn fake_plant(mesh: String, n: usize, period: f64, realtime: bool, kill: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let m = Mesh::join(&mesh, "fake-plant").unwrap();
        let publisher = m.plant_reading().unwrap().publisher_builder().create().unwrap();
        let wake = m.plant_reading_event().unwrap().notifier_builder().create().unwrap();
        let torques = m.plant_torques().unwrap().subscriber_builder().create().unwrap();
        let (mut q, mut dq, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut seq = 0u64;
        let mut applied = ipc_types::plant::NONE_APPLIED;
        let publish = |seq: u64, applied: u64, q: &[f64], dq: &[f64], flags: u32| {
            let mut r = PlantReading::empty(n);
            (r.seq, r.time, r.applied, r.flags) = (seq, seq as f64 * period, applied, flags);
            r.q[..n].copy_from_slice(q);
            r.dq[..n].copy_from_slice(dq);
            publisher.send_copy(r).unwrap();
            wake.notify().unwrap();
        };
        let step = |q: &mut [f64], dq: &mut [f64], u: &[f64]| {
            for j in 0..n {
                q[j] += dq[j] * period + 0.5 * u[j] * period * period;
                dq[j] += u[j] * period;
            }
        };
        let start = Instant::now();
        let mut last_sent = Instant::now();
        publish(0, applied, &q, &dq, 0);
        loop {
            if kill.load(Ordering::Relaxed) {
                return; // silent, as a killed process
            }
            let mut got = None;
            while let Some(t) = torques.receive().unwrap() {
                if t.flags & torque_flags::STOP != 0 {
                    publish(seq, applied, &q, &dq, reading_flags::STOPPED);
                    return;
                }
                got = Some(*t);
            }
            if realtime {
                if let Some(t) = got.filter(|t| t.seq == seq) {
                    u.copy_from_slice(&t.u[..n]);
                    applied = t.seq;
                }
                let next = Duration::from_secs_f64((seq + 1) as f64 * period);
                if start.elapsed() >= next {
                    step(&mut q, &mut dq, &u);
                    seq += 1;
                    publish(seq, applied, &q, &dq, 0);
                }
                std::thread::sleep(Duration::from_micros(50));
            } else {
                match got.filter(|t| t.seq == seq) {
                    Some(t) => {
                        u.copy_from_slice(&t.u[..n]);
                        step(&mut q, &mut dq, &u);
                        (applied, seq) = (seq, seq + 1);
                        publish(seq, applied, &q, &dq, 0);
                    }
                    None if seq == 0 && last_sent.elapsed() > Duration::from_millis(100) => {
                        publish(0, applied, &q, &dq, 0);
                        last_sent = Instant::now();
                    }
                    None => std::thread::sleep(Duration::from_micros(20)),
                }
            }
        }
    })
}

struct Outside {
    launch: Launch,
    mesh: Mesh,
    kill: Arc<AtomicBool>,
    fake: Option<JoinHandle<()>>,
}

impl Outside {
    fn new(clock: ClockMode, name: &str) -> Self {
        let mesh = Mesh::join(name, "gateway").unwrap();
        Self { launch: launch(clock), mesh, kill: Arc::new(AtomicBool::new(false)), fake: None }
    }

    /// The last fake: told to stop by its plant's drop, or killed.
    fn end_fake(&mut self) {
        if let Some(f) = self.fake.take() {
            self.kill.store(true, Ordering::Relaxed);
            f.join().unwrap();
        }
    }
}

impl Drop for Outside {
    fn drop(&mut self) {
        self.end_fake();
        ipc_types::mesh::remove_mesh_files(self.mesh.name());
    }
}

impl Subject for Outside {
    type P = ExternalPlant;
    fn make(&mut self) -> ExternalPlant {
        self.end_fake();
        self.kill = Arc::new(AtomicBool::new(false));
        let plant = ExternalPlant::open(&self.launch, &self.mesh).unwrap();
        let realtime = self.launch.run.clock == ClockMode::Realtime;
        let (name, n, period) = (self.mesh.name().to_string(), self.launch.joint.len(), self.launch.run.period);
        self.fake = Some(fake_plant(name, n, period, realtime, self.kill.clone()));
        plant
    }
    fn break_it(&mut self, _plant: &mut ExternalPlant) {
        self.kill.store(true, Ordering::Relaxed);
    }
}

/// One mesh per test process: iceoryx2's config (its prefix) is process-wide.
fn mesh_name(what: &str) -> String {
    format!("conf-{what}-{}", std::process::id())
}

#[test]
fn the_outside_plant_conforms_in_lockstep_and_in_realtime() {
    let name = mesh_name("ext");
    let mut lockstep = Outside::new(ClockMode::Lockstep, &name);
    check(&mut lockstep);
    drop(lockstep);
    let mut realtime = Outside::new(ClockMode::Realtime, &name);
    check(&mut realtime);
    let p = realtime.make();
    assert_eq!(p.pacing(), nm_plant::Pacing::Plant);
}
