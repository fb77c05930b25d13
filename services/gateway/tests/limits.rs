//! The gateway's limits on the measured state (docs/supervision.md,
//! "Limits"): a joint driven toward its position limit, or past its
//! velocity limit, is taken by its limit law at once and stops inside the
//! robot file's limit — on every robot; the event says which limit.

use ipc_types::{JointCommand, JointState, PlantState};
use nm_dynamics::Dynamics;
use nm_gateway::core::{Exchange, Tick};
use nm_plant::Pacing;

/// Every joint held where it starts by the plant's gravity and a PD (a
/// controller that does its job); joint `driven` pushed up its range by a
/// PD toward a target moving at `speed` (a runaway gain or reference), or,
/// with `speed` None, by 60 % of its effort limit.
struct Driver {
    model: nm_dynamics::SerialChain,
    driven: usize,
    speed: Option<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    limit: f64,
    q0: Vec<f64>,
    period: f64,
    state: Vec<(f64, f64)>,
    g: Vec<f64>,
    q: Vec<f64>,
    events: Vec<(u64, usize, u32, f64)>,
    max_q: f64,
    max_dq: f64,
    last: Option<PlantState>,
}

impl Exchange for Driver {
    fn begin(&mut self, _k: u64, _pacing: Pacing) -> anyhow::Result<()> {
        Ok(())
    }
    fn send(&mut self, _k: u64, states: &[JointState]) -> anyhow::Result<()> {
        for (s, st) in self.state.iter_mut().zip(states) {
            *s = (st.q, st.dq);
        }
        Ok(())
    }
    fn collect(&mut self, k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()> {
        for (q, s) in self.q.iter_mut().zip(&self.state) {
            *q = s.0;
        }
        self.model.gravity(&self.q, &mut self.g);
        for (j, slot) in got.iter_mut().enumerate() {
            let (q, dq) = self.state[j];
            let (kp, kd, q0) = (self.kp[j], self.kd[j], self.q0[j]);
            let u = self.g[j]
                + match self.speed {
                    Some(v) if j == self.driven => kp * (q0 + v * k as f64 * self.period - q) - kd * (dq - v),
                    None if j == self.driven => 0.6 * self.limit,
                    _ => kp * (q0 - q) - kd * dq,
                };
            *slot = Some(JointCommand::torque(k, j as u32 + 1, u));
        }
        Ok(())
    }
    fn limit(&mut self, k: u64, j: usize, which: u32, excess: f64) {
        self.events.push((k, j, which, excess));
    }
    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()> {
        self.max_q = self.max_q.max(out.q[self.driven]);
        if !self.events.is_empty() {
            self.max_dq = self.max_dq.max(out.dq[self.driven].abs());
        }
        self.last = Some(*out);
        Ok(())
    }
}

fn launch(file: &str, hold: bool) -> nm_config::Launch {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch").join(file);
    let mut l = nm_runtime::load_launch(&path).unwrap();
    l.run.duration = 6.0;
    // The velocity limit on (it is off by default), from the first tick.
    (l.supervise.velocity_trip, l.supervise.velocity_from) = (1.0, 0.0);
    if hold {
        l.supervise.on_limit = nm_config::LimitPolicy::Hold;
    }
    l
}

/// Drive joint `j` of `file` (policy hold); the driver afterwards.
fn drive(file: &str, j: usize, speed: Option<f64>) -> (Driver, nm_config::Launch) {
    let l = launch(file, true);
    let link = &l.robot().link[j];
    let mut x = Driver {
        model: nm_plant_sim::plant_robot(l.robot(), &l.plant.realism()).chain().unwrap(),
        driven: j,
        speed: speed.map(|f| f * link.velocity_limit),
        kp: l.joint.iter().map(|s| 4.0 * s.brake_kp.unwrap_or(0.0)).collect(),
        kd: l.joint.iter().map(|s| 2.0 * s.brake_kd.unwrap_or(0.0)).collect(),
        limit: link.effort_limit,
        q0: l.q0(),
        period: l.run.period,
        state: vec![(0.0, 0.0); l.joint.len()],
        g: vec![0.0; l.joint.len()],
        q: vec![0.0; l.joint.len()],
        events: vec![],
        max_q: f64::NEG_INFINITY,
        max_dq: 0.0,
        last: None,
    };
    Tick::new(&l, nm_plant_sim::open(&l).unwrap()).unwrap().run(&mut x).unwrap();
    (x, l)
}

const ROBOTS: [&str; 5] = ["two_dof.toml", "pa10_dnbc.toml", "anat_dnbc.toml", "ur5_dnbc.toml", "panda_dnbc.toml"];

#[test]
fn a_joint_run_toward_its_position_limit_stops_inside_it_on_every_robot() {
    for file in ROBOTS {
        let n = launch(file, true).joint.len();
        for j in 0..n {
            let (x, l) = drive(file, j, Some(0.5));
            let link = &l.robot().link[j];
            let hi = link.position_limits[1];
            let who = format!("{file} joint {} ({})", j + 1, link.name);
            let Some(&(_, joint, which, excess)) = x.events.first() else {
                // A joint whose range the 6 s ramp at half its speed cannot cross.
                assert!(x.max_q < hi - l.supervise.limit_margin, "{who}: past the limit without an event");
                continue;
            };
            assert_eq!(joint, j, "{who}: the event names the joint");
            assert_eq!(which, ipc_types::limit::POSITION_HIGH, "{who}: the upper position limit");
            assert!(excess >= 0.0 && excess < l.supervise.limit_margin, "{who}: crossed by {excess}");
            assert!(x.max_q < hi, "{who}: reached {} (the file's limit {hi})", x.max_q);
            let last = x.last.unwrap();
            assert_eq!(last.mode[j], ipc_types::joint_mode::LIMIT, "{who}: still on its limit law");
            assert!(last.dq[j].abs() < 0.05 * link.velocity_limit.max(0.1), "{who}: not at rest: {}", last.dq[j]);
            eprintln!(
                "{who}: stopped at {:.4} (limit law from {:.4}, file limit {hi})",
                x.max_q,
                hi - l.supervise.limit_margin
            );
        }
    }
}

#[test]
fn a_joint_pushed_past_its_velocity_limit_is_braked_on_every_robot() {
    for file in ROBOTS {
        let l = launch(file, true);
        // The first joint whose velocity limit the push reaches before its range's end.
        let hit = (0..l.joint.len()).find_map(|j| {
            let (x, _) = drive(file, j, None);
            let e = x.events.first().copied().filter(|e| e.2 == ipc_types::limit::VELOCITY)?;
            Some((j, x, e))
        });
        let Some((j, x, (_, _, _, excess))) = hit else {
            panic!("{file}: no joint reached its velocity limit under 60 % of its torque");
        };
        let v = l.robot().link[j].velocity_limit * l.supervise.velocity_trip;
        let last = x.last.unwrap();
        assert!(excess >= 0.0, "{file} joint {}", j + 1);
        assert!(last.dq[j].abs() < 0.05 * v, "{file} joint {}: still at {} rad/s", j + 1, last.dq[j]);
        assert!(x.max_q < l.robot().link[j].position_limits[1], "{file} joint {}: past its range", j + 1);
        eprintln!(
            "{file} joint {}: {:.3} rad/s at most after the limit law took it at {v} (+{excess:.4})",
            j + 1,
            x.max_dq
        );
    }
}

#[test]
fn under_on_limit_stop_the_run_ends_naming_the_joint_and_the_limit() {
    let l = launch("two_dof.toml", false);
    let mut x = drive("two_dof.toml", 1, Some(0.5)).0;
    x.events.clear();
    x.last = None;
    let err = Tick::new(&l, nm_plant_sim::open(&l).unwrap()).unwrap().run(&mut x).unwrap_err().to_string();
    assert!(err.contains("joint 2") && err.contains("upper position limit") && err.contains("on_limit"), "{err}");
    assert_eq!(x.events.len(), 1, "one crossing, then the end");
    assert_eq!(x.last.unwrap().tick, x.events[0].0, "the run ends with the tick that crossed");
}
