//! The ANAT over its serial link passes the plant conformance suite
//! (nm-plant) against the virtual device on a pseudo-terminal (in a thread
//! of this test). Broken, the device vanishes: the link is lost.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use nm_config::Launch;
use nm_plant::conformance::{check, Subject};
use nm_plant_anat::AnatPlant;

fn anat_serial() -> Launch {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/anat_serial.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let dir = path.parent().unwrap().to_path_buf();
    let load = move |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
        Ok((std::fs::read_to_string(dir.join(rel)).unwrap(), rel.to_string()))
    };
    Launch::parse(&text, "anat_serial.toml", &load).unwrap()
}

struct Anat {
    launch: Launch,
    device: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
}

impl Anat {
    fn end_device(&mut self) {
        if let Some((stop, t)) = self.device.take() {
            stop.store(true, Ordering::Relaxed);
            t.join().unwrap();
        }
    }
}

impl Drop for Anat {
    fn drop(&mut self) {
        self.end_device();
    }
}

impl Subject for Anat {
    type P = AnatPlant;
    fn make(&mut self) -> AnatPlant {
        self.end_device();
        let stop = Arc::new(AtomicBool::new(false));
        let (tty, thread) = nm_anat_device::spawn_in_thread(&self.launch, stop.clone()).unwrap();
        self.device = Some((stop, thread));
        AnatPlant::open(&self.launch, Some(&tty)).unwrap()
    }
    /// The robot file's gravity torque at the start: the lift falls onto
    /// its limit switch in 0.5 s without it.
    fn hold(&self, n: usize) -> Vec<f64> {
        use nm_dynamics::Dynamics;
        let mut g = vec![0.0; n];
        self.launch.robot().chain().unwrap().gravity(&self.launch.q0(), &mut g);
        g
    }
    /// The device gone (its pty closed), as a pulled cable.
    fn break_it(&mut self, _plant: &mut AnatPlant) {
        self.end_device();
    }
}

#[test]
fn the_anat_over_its_serial_link_conforms() {
    check(&mut Anat { launch: anat_serial(), device: None });
}
