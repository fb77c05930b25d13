//! A joint controller process: one per joint. It opens only its own joint's
//! services (`joint/<i>/…`) and the gateway's wake-up event, so it physically
//! cannot see another joint's state.

mod ipc;
pub mod step;

use anyhow::{bail, Context};
use ipc_types::{process_kind, state_flags, Mesh};
use nm_runtime::{stop_requested, MeshArgs};

use crate::ipc::Ports;
use crate::step::{build_controller, ReferenceRing, Stepper};

/// Arguments of `neuromesh joint` (started by `neuromesh run`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// The joint this process controls, 1-based.
    #[arg(long)]
    pub joint: u32,
}

/// Run the controller of one joint until the last tick or a stop signal.
pub fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity(&format!("nm-joint-{}", args.joint));
    let launch = args.mesh.load()?;
    let j = args.joint as usize;
    if j == 0 || j > launch.joint.len() {
        bail!("{}: there is no joint {j} (the file has {})", args.mesh.launch.display(), launch.joint.len());
    }
    let controller = build_controller(&launch, j - 1)
        .with_context(|| format!("{}: joint {j}", args.mesh.launch.display()))?;
    let mesh = Mesh::join(&args.mesh.mesh, &format!("joint-{j}"))?;
    let ports = Ports::open(&mesh, args.joint)?;
    let mut refs = ReferenceRing::new();
    await_references(&ports, &mut refs, args.joint)?;
    let _announcement = mesh.announce(process_kind::JOINT, args.joint)?;
    serve(&ports, refs, Stepper::new(controller, args.joint))
}

/// Announce only once the reference windows are flowing, so the first tick
/// never waits for them (iceoryx2 hands the history to a new subscriber when
/// the generator next sends or refreshes its connections).
fn await_references(ports: &Ports, refs: &mut ReferenceRing, joint: u32) -> anyhow::Result<()> {
    let give_up = nm_runtime::monotonic_ns() + 30_000_000_000;
    loop {
        ports.drain_references(refs)?;
        if refs.newest().is_some() {
            return Ok(());
        }
        if stop_requested() {
            bail!("joint {joint}: stopped during start-up");
        }
        if nm_runtime::monotonic_ns() > give_up {
            bail!("joint {joint}: no reference windows from the reference generator within 30 s");
        }
        ports.wait(std::time::Duration::from_millis(100));
    }
}

/// The loop: sleep until woken; when the state of a new tick and its reference
/// are both in, compute and publish the command.
fn serve(ports: &Ports, mut refs: ReferenceRing, mut stepper: Stepper) -> anyhow::Result<()> {
    let mut pending = None;
    loop {
        if stop_requested() {
            return Ok(());
        }
        ports.wait(std::time::Duration::from_millis(100));
        ports.drain_references(&mut refs)?;
        if let Some(s) = ports.latest_state()? {
            if stepper.is_new(s.tick) {
                pending = Some(s);
            }
        }
        let Some(state) = pending else { continue };
        let Some(window) = refs.get(state.tick) else { continue };
        let command = stepper.step(&state, window);
        ports.send_command(command)?;
        pending = None;
        if state.flags & state_flags::LAST_TICK != 0 {
            return Ok(());
        }
    }
}
