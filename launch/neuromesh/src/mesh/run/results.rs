//! A run from start to end, and what it leaves: the phases in order
//! (`Launcher::run`; on a controllers' host `run_controllers_host`), the
//! processes stopped, then results.json and the table (or a controllers'
//! host's host.json), with the bridge's report of a mesh across hosts.

use std::time::Duration;

use anyhow::{bail, Context};
use nm_runtime::monotonic_ns;

use super::{End, Launcher};
use crate::mesh::children::{describe, stop_all};
use crate::mesh::record::{table, write_results};

impl Launcher<'_> {
    /// Start every process, watch the run, stop what is left, write the results.
    pub(super) fn run(mut self) -> anyhow::Result<()> {
        if self.share.as_ref().is_some_and(|s| !s.gateway) {
            return self.run_controllers_host();
        }
        let outcome = self.start_device().and_then(|()| self.start_mesh()).and_then(|()| self.watch_run());
        let device_status = self.stop_processes(outcome.is_ok());
        self.drain()?;
        self.rec.statuses.close();
        self.log_statuses();
        self.drain_events();
        let (joints, mut run) =
            self.rec.finish(self.launch, &self.name, &self.sup.joint_restarts(self.launch.joint.len()))?;
        if self.share.is_some() {
            // The bridge's round trips of the remote joints and the commands that arrived.
            let v = self.bridge_report();
            run.remote_round_trip_us = v.as_ref().map(|v| v["remote_round_trip_us"].clone());
            run.remote_commands_in = v.map(|v| v["remote_commands_in"].clone());
        }
        write_results(&self.args.out, &joints, &run)?;
        println!("{}", table(&joints, &run));
        println!("results: {}", self.args.out.join("results.json").display());
        let outcome = outcome.map_err(|e| match device_status {
            // A device that died on its own (not stopped by us) is part of the story.
            Some((name, st)) if !st.success() => e.context(format!("the {name} ended with {}", describe(st))),
            _ => e,
        });
        match outcome? {
            End::StoppedByCtl => println!("stopped by `neuromesh ctl stop` at tick {}", run.ticks_received),
            End::Completed if !run.complete => {
                bail!(
                    "run incomplete: {} of {} ticks received, {} lost",
                    run.ticks_received,
                    run.ticks_expected,
                    run.lost_samples
                )
            }
            End::Completed => {}
        }
        Ok(())
    }

    /// A controllers' host of a mesh across hosts: the bridge first (it makes
    /// this host's tick signal and brings the windows), then the controllers
    /// placed here; supervised until the bridge ends (after the last tick);
    /// this host's part of the results in `host.json`.
    fn run_controllers_host(mut self) -> anyhow::Result<()> {
        let outcome = self.start_mesh().and_then(|()| self.watch_run());
        self.stop_processes(outcome.is_ok());
        self.drain_events();
        let share = self.share.clone().expect("a controllers' host");
        let joints: Vec<serde_json::Value> = self
            .sup
            .procs
            .iter()
            .filter(|p| p.joint > 0)
            .map(|p| serde_json::json!({ "joint": p.joint, "restarts": p.restarts, "last_fault": p.last_fault }))
            .collect();
        // What this host's bridge took of its controllers' commands to send
        // (the gateway's host counts what arrived).
        let bridge = self.bridge_report();
        let part = serde_json::json!({
            "host": share.host,
            "commands_out": bridge.map(|b| b["commands_out"].clone()),
            "mesh": share.key,
            "gateway_host": self.launch.gateway_host(),
            "joints": joints,
            "completed": outcome.is_ok(),
        });
        let path = self.args.out.join("host.json");
        std::fs::write(&path, serde_json::to_string_pretty(&part)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("host part: {}", path.display());
        outcome.map(|_| ())
    }

    /// The bridge's `bridge.json` in the run directory, written as it ended (None: none, or unreadable).
    fn bridge_report(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(self.args.out.join("bridge.json")).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Stop every process still running, in order; the plant's own
    /// process's name and exit status (the virtual device, the outside
    /// plant) if it had ended on its own.
    fn stop_processes(&mut self, completed: bool) -> Option<(String, std::process::ExitStatus)> {
        self.sup.ending();
        stop_all(self.sup.children(), Duration::from_secs(3));
        // The logger finishes on its own after the last tick (flushing its
        // recording); only a run that ended otherwise stops it.
        if let Some(l) = self.logger.as_mut() {
            let until = monotonic_ns() + if completed { 30_000_000_000 } else { 0 };
            while l.poll().is_none() && monotonic_ns() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            stop_all(vec![l], Duration::from_secs(10));
        }
        // The plant's process last: the gateway's final zero-PWM frame (or
        // stop) must reach it. It ended on its own if it is gone already.
        let d = self.device.as_mut()?;
        let own = d.poll();
        stop_all(vec![&mut *d], Duration::from_secs(2));
        own.map(|st| (d.name.clone(), st))
    }
}
