//! The gravity fallback holds the arm with the robot file's model — what the
//! controllers are told — not with the simulated plant's truth: a payload
//! the robot file does not know makes a held joint sag, as it would on a
//! real arm (docs/supervision.md, "Fallback law").

use ipc_types::{JointCommand, JointState, PlantState};
use nm_dynamics::Dynamics;
use nm_gateway::core::{Exchange, Tick};
use nm_plant::Pacing;

/// Answers the first `answer` ticks with the plant's own gravity torque at
/// the measured position (the arm held still, as a perfect controller
/// would), then falls silent: every joint gets its fallback.
struct HoldThenSilent {
    plant_model: nm_dynamics::SerialChain,
    answer: u64,
    q: Vec<f64>,
    g: Vec<f64>,
    last: Option<PlantState>,
}

impl Exchange for HoldThenSilent {
    fn begin(&mut self, _k: u64, _pacing: Pacing) -> anyhow::Result<()> {
        Ok(())
    }
    fn send(&mut self, _k: u64, states: &[JointState]) -> anyhow::Result<()> {
        for (q, s) in self.q.iter_mut().zip(states) {
            *q = s.q;
        }
        Ok(())
    }
    fn collect(&mut self, k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()> {
        if k < self.answer {
            self.plant_model.gravity(&self.q, &mut self.g);
            for (j, slot) in got.iter_mut().enumerate() {
                *slot = Some(JointCommand::torque(k, j as u32 + 1, self.g[j]));
            }
        }
        Ok(())
    }
    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()> {
        self.last = Some(*out);
        Ok(())
    }
}

/// The PA10 (every joint's fallback `gravity`), held still for 0.1 s, then
/// on its fallbacks for the rest of 4 s, with `payload` kg the robot file
/// does not know on its last link: the final state and the launch file.
fn held_by_fallback(payload: f64) -> (PlantState, nm_config::Launch) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/pa10_dnbc.toml");
    let mut launch = nm_runtime::load_launch(&path).unwrap();
    launch.plant.payload = payload;
    launch.run.duration = 4.0;
    assert!(launch.joint.iter().all(|j| j.fallback == nm_config::Fallback::Gravity));
    let plant_model = nm_plant_sim::plant_robot(launch.robot(), &launch.plant.realism()).chain().unwrap();
    let n = launch.joint.len();
    let answer = (0.1 / launch.run.period) as u64;
    let mut x = HoldThenSilent { plant_model, answer, q: vec![0.0; n], g: vec![0.0; n], last: None };
    Tick::new(&launch, nm_plant_sim::open(&launch).unwrap()).unwrap().run(&mut x).unwrap();
    (x.last.unwrap(), launch)
}

#[test]
fn a_payload_the_robot_file_does_not_know_makes_the_held_joints_sag_by_its_weight() {
    let (nominal, launch) = held_by_fallback(0.0);
    let (loaded, _) = held_by_fallback(3.0);
    let n = launch.joint.len();
    let q0 = launch.q0();
    let model = launch.robot().chain().unwrap();
    let plant =
        nm_plant_sim::plant_robot(launch.robot(), &nm_config::Realism { payload: 3.0, ..launch.plant.realism() })
            .chain()
            .unwrap();
    // Without a payload the model is the plant: the fallback holds the arm where it was.
    for j in 0..n {
        let sag = (nominal.q[j] - q0[j]).abs();
        assert!(sag < 1e-4, "no payload: joint {} moved {sag} rad under its gravity fallback", j + 1);
    }
    // With one, at rest the PD carries what the model misses:
    // kp (q - q_hold) = g_model(q) - g_plant(q), joint by joint. (A joint
    // whose PD is soft next to its viscous friction creeps there for
    // longer than the run: the PA10's wrist, joint 6. The joints still
    // moving are not held to it.)
    let q = &loaded.q[..n];
    let (mut g_model, mut g_plant) = (vec![0.0; n], vec![0.0; n]);
    model.gravity(q, &mut g_model);
    plant.gravity(q, &mut g_plant);
    let (mut sagged, mut settled) = (0, vec![]);
    for j in 0..n {
        let kp = launch.joint[j].brake_kp.unwrap();
        let (pd, missing) = (kp * (q[j] - q0[j]), g_model[j] - g_plant[j]);
        if loaded.dq[j].abs() > 1e-3 {
            continue;
        }
        settled.push(j + 1);
        assert!(
            (pd - missing).abs() <= 0.02 * missing.abs() + 1e-3,
            "joint {}: the PD carries {pd} N m, the payload the model misses weighs {missing} N m",
            j + 1
        );
        sagged += usize::from(missing.abs() > 1.0 && (q[j] - q0[j]).abs() > 1e-3);
    }
    assert!(settled.contains(&2) && settled.contains(&4), "shoulder and elbow still moving: {:?}", &loaded.dq[..n]);
    assert!(sagged >= 2, "the payload should pull at least two joints down by over a milliradian: {:?}", &q[..n]);
}
