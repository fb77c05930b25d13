//! `nm-bridge`: a mesh across hosts (docs/distributed.md). One per host,
//! started by that host's launcher; the only process that links zenoh.
//!
//! For every joint whose controller runs on another host it carries exactly
//! the services that controller uses between this host's iceoryx2 and Zenoh
//! key expressions under `neuromesh/<mesh>/`:
//!
//! * on the gateway's host: the joint's state and reference windows out, its
//!   commands in (published on `joint/<i>/command` and counted into the tick's
//!   answers, exactly as a local controller does), its readiness (announced
//!   on `mesh/ready` for it) and its host's events in;
//! * on the controller's host: the state and windows in (the bridge plays the
//!   gateway's part of the tick signal there: reset, publish, broadcast), the
//!   command, readiness and events out.
//!
//! The controller process is unchanged: it cannot tell its gateway is remote.
//! The payloads cross as fixed-size little-endian records (`ipc_types::wire`),
//! written into stack buffers: this code allocates nothing per tick (Zenoh
//! itself takes one reference-counted buffer per message).

#![forbid(unsafe_code)]

mod gateway_side;
mod keys;
mod remote_side;

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    name = "nm-bridge",
    version,
    about = "The neuromesh bridge: carries remote joints' services between this host's mesh and Zenoh (started by `neuromesh run`)"
)]
pub struct Args {
    /// This host's mesh (the local iceoryx2 mesh name).
    #[arg(long)]
    pub mesh: String,
    /// The resolved launch file the launcher wrote.
    #[arg(long)]
    pub launch: PathBuf,
    /// This host's name (a `[hosts]` entry of the launch file).
    #[arg(long)]
    pub host: String,
    /// The mesh's name across its hosts: the Zenoh keys are under `neuromesh/<KEY>/`.
    #[arg(long)]
    pub key: String,
}

/// Per joint, a count: `{"2": 1540, …}`.
fn per_joint_counts(joints: &[u32], counts: &[u64]) -> serde_json::Value {
    joints
        .iter()
        .zip(counts)
        .map(|(j, n)| (j.to_string(), serde_json::json!(n)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// Write this bridge's `bridge.json` into its run directory `out`, which
/// its host's launcher reads into run.json or host.json once it has ended.
fn write_report(out: &std::path::Path, report: serde_json::Value) {
    let path = out.join("bridge.json");
    if let Err(e) = std::fs::write(&path, report.to_string() + "\n") {
        eprintln!("bridge: cannot write {}: {e}", path.display());
    }
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    nm_runtime::exit_code("nm-bridge", run(&args))
}

fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-bridge");
    let launch = nm_runtime::load_launch(&args.launch)?;
    let Some(gateway) = launch.gateway_host().map(str::to_string) else {
        bail!("{}: no [hosts]: a mesh on one host needs no bridge", args.launch.display());
    };
    let keys = keys::Keys::new(&args.key);
    // The bridge is on the tick path of its remote joints: it runs at the
    // control processes' priority, and so do the Zenoh threads the session
    // starts (they inherit it), but beside the control CPU (docs/distributed.md).
    nm_runtime::apply_knobs_beside(&launch, "bridge");
    let session = open_session(&launch, &args.host, &keys)?;
    let result = if args.host == gateway {
        gateway_side::run(args, &launch, &session, &keys)
    } else {
        remote_side::run(args, &launch, &session, &keys)
    };
    let _ = zenoh::Wait::wait(session.close());
    result
}

/// A Zenoh peer session on `host`'s endpoints from the launch file; no
/// multicast scouting (a mesh talks only to the endpoints it names).
fn open_session(launch: &nm_config::Launch, host: &str, keys: &keys::Keys) -> anyhow::Result<zenoh::Session> {
    let Some(h) = launch.hosts.get(host) else {
        let known: Vec<&str> = launch.hosts.keys().map(String::as_str).collect();
        bail!("there is no [hosts.{host}] in the launch file; its hosts are {}", known.join(", "));
    };
    let list = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: &str| {
        c.insert_json5(key, value).map_err(|e| anyhow::anyhow!("zenoh configuration {key} = {value}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "listen/endpoints", &list(&h.listen))?;
    set(&mut c, "connect/endpoints", &list(&h.connect))?;
    // The per-tick messages (states, commands; the windows ride along) go
    // out at once, never held for batching, ahead of anything else, and are
    // never dropped: Zenoh's default for a put is to drop it when its queue
    // (two batches) stays full for 1 ms, and under load a dropped reference
    // window left the remote controller waiting for it for good (seen: the
    // lockstep watchdog, beside two CPU hogs). Blocking holds the bridge's
    // sender instead; a late state in realtime is a missed tick, as for a
    // local joint.
    set(
        &mut c,
        "qos/publication",
        &format!(
            r#"[{{ key_exprs: ["{}/joint/**"], config: {{ express: true, priority: "real_time", congestion_control: "block" }} }}]"#,
            keys.root()
        ),
    )?;
    zenoh::Wait::wait(zenoh::open(c))
        .map_err(|e| {
            anyhow::anyhow!(
                "host {host}: cannot open the Zenoh session (listen {:?}, connect {:?}): {e}",
                h.listen,
                h.connect
            )
        })
        .context("bridge")
}
