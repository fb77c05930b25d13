//! `neuromesh ctl --mesh NAME status | kill J | restart J | stop`: talk to a
//! running mesh's launcher over the mesh's own control service.

use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::{ctl_command, get_str, process_state, CtlRequest, CtlResponse, Mesh};

/// Arguments of `neuromesh ctl`.
#[derive(Debug, Clone, clap::Args)]
pub struct CtlArgs {
    /// The mesh name `neuromesh run` printed at start ("mesh: NAME").
    #[arg(long)]
    pub mesh: String,
    #[command(subcommand)]
    pub command: CtlCommand,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum CtlCommand {
    /// Every process with its state, pid, restarts, fallback ticks and last fault.
    Status,
    /// SIGKILL one joint's controller, as a crash would (its restart policy decides what follows).
    Kill { joint: u32 },
    /// Stop one joint's controller and start it again now (it resumes from its snapshot).
    Restart { joint: u32 },
    /// Stop the whole mesh (results are written).
    Stop,
}

pub fn ctl(args: &CtlArgs) -> anyhow::Result<()> {
    if !ipc_types::names::valid_mesh_name(&args.mesh) || !ipc_types::mesh::config_path(&args.mesh).exists() {
        bail!("no mesh named {:?} is running on this machine (`neuromesh run` prints the name at start)", args.mesh);
    }
    let mesh = Mesh::join(&args.mesh, &format!("ctl-{}", std::process::id()))?;
    let service = mesh.control_open().with_context(|| format!("mesh {:?} has no launcher answering", args.mesh))?;
    let client = service.client_builder().create().context("ctl: client")?;
    let (command, joint) = match args.command {
        CtlCommand::Status => (ctl_command::STATUS, 0),
        CtlCommand::Kill { joint } => (ctl_command::KILL, joint),
        CtlCommand::Restart { joint } => (ctl_command::RESTART, joint),
        CtlCommand::Stop => (ctl_command::STOP, 0),
    };
    let pending = client.send_copy(CtlRequest { command, joint }).context("ctl: send")?;
    let every = nm_runtime::sleep_for(Duration::from_millis(5));
    let resp: CtlResponse = nm_runtime::wait_for(Duration::from_secs(3), every, || {
        Ok(pending.receive().context("ctl: receive")?.map(|r| *r.payload()))
    })
    .map_err(|e| match e {
        nm_runtime::WaitEnd::Failed(e) => e,
        _ => anyhow::anyhow!("mesh {:?}: the launcher did not answer within 3 s", args.mesh),
    })?;
    print_status(&resp);
    let message = get_str(&resp.message);
    if resp.ok == 0 {
        bail!("{message}");
    }
    if !message.is_empty() {
        println!("{message}");
    }
    Ok(())
}

fn print_status(r: &CtlResponse) {
    println!("tick {}", r.tick);
    println!("{:<10} {:<9} {:>8} {:>8} {:>14}  last fault", "process", "state", "pid", "restarts", "fallback ticks");
    for p in &r.processes[..r.count as usize] {
        let state = match p.state {
            process_state::STARTING => "starting",
            process_state::RUNNING => "running",
            process_state::BACKOFF => "back-off",
            _ => "stopped",
        };
        let pid = if p.pid == 0 { "-".to_string() } else { p.pid.to_string() };
        let fb = if p.joint == 0 { "-".to_string() } else { p.fallback_ticks.to_string() };
        println!(
            "{:<10} {:<9} {:>8} {:>8} {:>14}  {}",
            get_str(&p.name),
            state,
            pid,
            p.restarts,
            fb,
            get_str(&p.last_fault)
        );
    }
}
