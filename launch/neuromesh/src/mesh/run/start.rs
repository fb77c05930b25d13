//! Starting a run: the virtual ANAT device (when the launch file asks for
//! it), the gateway (or, on a controllers' host, the bridge) and the wait
//! until it is up, the rerun logger, then the reference and the joints'
//! controllers; what each announces on mesh/ready.

use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::process_kind;
use nm_runtime::{sleep_for, wait_for, WaitEnd};

use crate::mesh::children::{describe, spawn, spawn_program, stop_all, MeshChild};
use crate::mesh::supervise::Supervisor;

use super::{Launcher, Watch};

impl Launcher<'_> {
    /// The plant's own process, if the launch file has one: the virtual
    /// ANAT device, or the outside plant's `[plant.external] command`.
    pub(super) fn start_device(&mut self) -> anyhow::Result<()> {
        self.start_virtual_anat()?;
        self.start_external_plant()
    }

    /// With `[plant.external] command`: start it in the launch file's
    /// directory, with the mesh, the period, the clock, the joints' names
    /// and the start position appended (docs/external-plant.md).
    fn start_external_plant(&mut self) -> anyhow::Result<()> {
        let l = self.launch;
        let Some(command) = l.plant.external.as_ref().map(|e| &e.command).filter(|c| !c.is_empty()) else {
            return Ok(());
        };
        let dir = self.args.launch.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        let csv = |v: Vec<String>| v.join(",");
        let mut args = command[1..].to_vec();
        args.extend([
            "--mesh".to_string(),
            self.name.clone(),
            "--period".to_string(),
            l.run.period.to_string(),
            "--clock".to_string(),
            format!("{:?}", l.run.clock).to_lowercase(),
            "--joints".to_string(),
            csv(l.robot().link.iter().map(|k| k.name.clone()).collect()),
            "--q0".to_string(),
            csv(l.q0().iter().map(|q| q.to_string()).collect()),
        ]);
        let program = std::path::Path::new(&command[0]);
        let d = self.device.insert(
            spawn_program("outside plant", program, &args, Some(dir))
                .with_context(|| format!("[plant.external] command {:?} (run in {})", command, dir.display()))?,
        );
        println!("outside plant: pid {} ({})", d.pid(), command.join(" "));
        Ok(())
    }

    /// With `plant.serial.port = "virtual"`: start the virtual ANAT device, wait
    /// for its tty, and point the gateway at it.
    fn start_virtual_anat(&mut self) -> anyhow::Result<()> {
        let l = self.launch;
        if l.plant.backend != nm_config::Backend::Anat
            || l.plant.serial.as_ref().is_none_or(|s| s.port != nm_config::VIRTUAL_PORT)
        {
            return Ok(());
        }
        let out = &self.args.out;
        let path_file = out.join("device.tty");
        let _ = std::fs::remove_file(&path_file);
        let report = out.join("device.json");
        let extra = [
            "--path-file".to_string(),
            path_file.display().to_string(),
            "--report".to_string(),
            report.display().to_string(),
        ];
        let d = self.device.insert(spawn("virtual ANAT device", "anat-device", &self.name, &self.resolved, &extra)?);
        let tty = wait_for(Duration::from_secs(10), sleep_for(Duration::from_millis(5)), || {
            if let Ok(tty) = std::fs::read_to_string(&path_file) {
                return Ok(Some(tty));
            }
            match d.poll() {
                Some(st) => bail!("the virtual ANAT device stopped during start-up: {}", describe(st)),
                None => Ok(None),
            }
        })
        .map_err(|e| match e {
            WaitEnd::Failed(e) => e,
            _ => anyhow::anyhow!("the virtual ANAT device did not open its tty within 10 s"),
        })?;
        println!("virtual ANAT device: pid {} on {tty}", d.pid());
        self.sup.gateway_args(vec!["--port".into(), tty]);
        Ok(())
    }

    /// Start the first process — the gateway, or on a controllers' host the
    /// bridge — and wait until it is up, then the logger (if asked for, on
    /// the gateway's host), the reference and the joints (so the first
    /// process's subscriber sees their announcements).
    pub(super) fn start_mesh(&mut self) -> anyhow::Result<()> {
        let controllers_host = self.share.as_ref().is_some_and(|s| !s.gateway);
        self.sup.start(0, false)?;
        self.wait_ready(if controllers_host { process_kind::BRIDGE } else { process_kind::GATEWAY })?;
        if !controllers_host && self.launch.viewer.enabled() {
            self.logger = self.start_logger()?;
        }
        for i in 1..self.sup.procs.len() {
            self.sup.start(i, false)?;
        }
        let pids: Vec<String> = self
            .sup
            .procs
            .iter()
            .filter(|p| !p.remote)
            .map(|p| format!("{} {}", p.name, p.child.as_ref().map_or(0, |c| c.pid())))
            .collect();
        println!("processes: {}", pids.join(", "));
        Ok(())
    }

    /// Start the rerun logger (`nm-logger`, beside this executable) and wait
    /// until it is subscribed, so it sees tick 0. It is never required: if it
    /// cannot start, the run goes on without it and says so.
    fn start_logger(&mut self) -> anyhow::Result<Option<MeshChild>> {
        let exe = std::env::current_exe().context("cannot find the neuromesh executable")?;
        let program = exe.with_file_name("nm-logger");
        if !program.exists() {
            eprintln!("neuromesh: the logger is not built ({} is missing): `cargo build --release -p nm-logger`; running without a viewer or recording", program.display());
            return Ok(None);
        }
        // The viewer settings travel as they are, in the resolved launch
        // file's [viewer] (a relative `save` is beside it, in --out).
        let a: Vec<String> =
            vec!["--mesh".into(), self.name.clone(), "--launch".into(), self.resolved.display().to_string()];
        let mut child = spawn_program("logger", &program, &a, None)?;
        let (watch, sup) = (&self.watch, &mut self.sup);
        let up = wait_for(Duration::from_secs(20), sleep_for(Duration::from_millis(5)), || {
            if take_ready(watch, sup, Some(process_kind::LOGGER))? {
                return Ok(Some(true));
            }
            match child.poll() {
                Some(st) => {
                    eprintln!("neuromesh: the logger stopped during start-up ({}); running without it", describe(st));
                    Ok(Some(false))
                }
                None => Ok(None),
            }
        });
        match up {
            Ok(true) => {
                println!("logger: pid {}", child.pid());
                Ok(Some(child))
            }
            Ok(false) => Ok(None),
            Err(WaitEnd::Failed(e)) => Err(e),
            Err(_) => {
                eprintln!("neuromesh: the logger did not come up within 20 s; running without it");
                stop_all(vec![&mut child], Duration::from_secs(2));
                Ok(None)
            }
        }
    }

    /// Wait until a process of `kind` announces itself; fail if a child dies first.
    fn wait_ready(&mut self, kind: u32) -> anyhow::Result<()> {
        let (watch, sup) = (&self.watch, &mut self.sup);
        wait_for(Duration::from_secs(30), sleep_for(Duration::from_millis(5)), || {
            if take_ready(watch, sup, Some(kind))? {
                return Ok(Some(()));
            }
            for p in sup.procs.iter_mut() {
                if let Some(status) = p.child.as_mut().and_then(|c| c.poll()) {
                    bail!("{} stopped during start-up: {}", p.name, describe(status));
                }
            }
            Ok(None)
        })
        .map_err(|e| match e {
            WaitEnd::Failed(e) => e,
            _ => anyhow::anyhow!("start-up did not complete (process kind {kind} never announced itself)"),
        })
    }
}

/// Mark every process announced on mesh/ready as up; whether one of `kind`
/// announced itself (it stops at that one; the rest stay for the next call).
pub(super) fn take_ready(watch: &Watch, sup: &mut Supervisor, kind: Option<u32>) -> anyhow::Result<bool> {
    while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
        sup.mark_ready(r.pid);
        if Some(r.kind) == kind {
            return Ok(true);
        }
    }
    Ok(false)
}
