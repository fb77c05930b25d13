//! The simulated plant (`[plant] backend = "sim"`): the launch file's robot
//! integrated by RK4 with its encoders, and, where the launch file asks, what
//! a real arm adds (docs/plant-realism.md): a delay, a motor lag, encoder
//! noise, torque ripple, more friction, an unknown payload, disturbance
//! torques, locked joints.
//!
//! Inside, the plant is a stack of [`Stage`]s (the integrated arm, then the
//! disturbances, then the drives' and sensors' effects); outside it is one
//! [`nm_plant::Plant`], [`SimPlant`], which keeps the interface's rules.

#![forbid(unsafe_code)]

mod disturbance;
mod locked;
mod realism;

pub use disturbance::DisturbedPlant;
pub use locked::LockedPlant;
pub use realism::{plant_robot, RealisticPlant, RIPPLE_ORDER};

use nm_config::Launch;
use nm_dynamics::{ArmSimulator, Dynamics, Encoder, LockedArm};
use nm_plant::{FaultKind, Guard, Pacing, Plant, PlantFault, Readings};

/// One layer of the simulated plant: the integrated arm, or an effect
/// around the layer inside it.
pub trait Stage {
    /// The sensors now (call once per period: the velocity is differentiated).
    fn measure(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]);
    /// The true state.
    fn truth(&self, q: &mut [f64], dq: &mut [f64]);
    /// Apply `u` (zero-order hold) for one period; Err: the integration
    /// failed (the message says with what).
    fn step(&mut self, u: &[f64], period: f64) -> Result<(), String>;
}

impl<D: Dynamics> Stage for ArmSimulator<D> {
    fn measure(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]) {
        ArmSimulator::measure(self, period, q, dq);
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        q.copy_from_slice(self.q());
        dq.copy_from_slice(self.dq());
    }
    fn step(&mut self, u: &[f64], period: f64) -> Result<(), String> {
        if ArmSimulator::step(self, u, period) {
            Ok(())
        } else {
            Err(format!("integration failed (u = {u:?}, q = {:?})", self.q()))
        }
    }
}

/// The simulated plant as the gateway sees it: a [`Stage`] stack with the
/// plant interface's rules, its time counted in periods.
pub struct SimPlant {
    stages: Box<dyn Stage>,
    guard: Guard,
    n: usize,
    period: f64,
    /// Periods applied so far: this reading is at k T.
    k: u64,
}

impl SimPlant {
    /// `stages` (n joints) driven at `period`.
    pub fn new(stages: Box<dyn Stage>, n: usize, period: f64) -> Self {
        Self { stages, guard: Guard::new("the simulated plant", n), n, period, k: 0 }
    }
}

impl Plant for SimPlant {
    fn joints(&self) -> usize {
        self.n
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn pacing(&self) -> Pacing {
        Pacing::Caller
    }
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
        self.guard.read()?;
        self.stages.measure(self.period, &mut r.q, &mut r.dq);
        r.time = self.k as f64 * self.period;
        r.current.fill(f64::NAN);
        r.fresh.fill(true);
        r.bad.fill(0);
        Ok(())
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) -> bool {
        self.stages.truth(q, dq);
        true
    }
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        // Refused (not finite, out of turn): nothing was applied, and a
        // simulator's motors stop by not being integrated.
        self.guard.write(u)?;
        if let Err(why) = self.stages.step(u, self.period) {
            let what = format!("the simulated plant: {why}, at t = {:.4} s", self.k as f64 * self.period);
            return Err(self.guard.fail(PlantFault::new(0, FaultKind::Integration, what)));
        }
        self.k += 1;
        Ok(())
    }
    fn stop(&mut self) -> Result<(), PlantFault> {
        self.guard.stop();
        Ok(())
    }
}

/// The simulated plant a launch file names: the robot's serial chain (with
/// the realism keys' friction and payload), its encoders, the `[plant]`
/// initial state, RK4 with the run's sub-steps, then the disturbances and
/// the drives' effects where asked.
pub fn open(launch: &Launch) -> anyhow::Result<Box<dyn Plant>> {
    Ok(Box::new(SimPlant::new(stages(launch)?, launch.joint.len(), launch.run.period)))
}

/// The [`Stage`] stack of [`open`].
pub fn stages(launch: &Launch) -> anyhow::Result<Box<dyn Stage>> {
    let realism = launch.plant.realism();
    let robot = plant_robot(launch.robot(), &realism);
    let chain = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
    let resolutions = robot.encoder_resolutions();
    let encoders: Vec<Encoder> = resolutions.iter().copied().map(Encoder::with_resolution).collect();
    let n = robot.joints();
    let (q0, dq0, substeps) = (launch.q0(), vec![0.0; n], launch.run.substeps);
    let mut stage: Box<dyn Stage> = if launch.plant.lock.is_empty() {
        Box::new(ArmSimulator::new(chain, &q0, &dq0, &encoders, substeps))
    } else {
        let locked: Vec<bool> = (1..=n).map(|j| launch.plant.lock.contains(&j)).collect();
        let arm = LockedArm::new(chain, &locked, locked_motion(launch), &q0, &dq0, &encoders, substeps);
        Box::new(LockedPlant::new(arm))
    };
    let d = &launch.plant.disturbance;
    if !d.is_empty() {
        stage = Box::new(DisturbedPlant::new(stage, n, d, launch.run.period, realism.seed));
    }
    if !realism.acts_on_signals() {
        return Ok(stage);
    }
    let prismatic: Vec<bool> = robot.link.iter().map(|l| l.joint == nm_config::robot::JointKind::Prismatic).collect();
    Ok(Box::new(RealisticPlant::new(stage, realism, &resolutions, &prismatic)))
}

/// The motion of a locked joint: the launch file's reference (position,
/// velocity, acceleration at t). Motion commands (`neuromesh ctl move`) do
/// not reach it: a locked joint follows the reference the run started with.
fn locked_motion(launch: &Launch) -> impl Fn(usize, f64) -> [f64; 3] + 'static {
    let trajectory = launch.trajectory();
    move |j, t| trajectory.sample(j, t).map_or([f64::NAN; 3], |s| [s.q, s.dq, s.ddq])
}
