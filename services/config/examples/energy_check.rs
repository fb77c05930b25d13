//! Energy drift of a robot file's chain with no friction and no torque (RK4, 1 ms, 5 s).
use nm_dynamics::{Dynamics, Rk4};
fn main() {
    let path = std::env::args().nth(1).expect("robot file");
    let robot = nm_config::RobotFile::parse(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    let chain = robot.chain().unwrap().without_armature_and_friction();
    let n = chain.dof();
    let mut q: Vec<f64> =
        (0..n).map(|j| if j == 0 && robot.link[0].position_limits[0] > 0.0 { 0.9 } else { 0.3 }).collect();
    let mut dq = vec![0.0; n];
    let mut rk = Rk4::new(n);
    let e0 = chain.energy(&q, &dq);
    let mut worst: f64 = 0.0;
    for _ in 0..5000 {
        assert!(rk.step(&chain, &mut q, &mut dq, &vec![0.0; n], 0.001));
        worst = worst.max((chain.energy(&q, &dq) - e0).abs());
    }
    println!("E0 {e0:.6} J, worst drift {worst:.3e} J, final q {q:?}");
}
