//! `neuromesh ctl --mesh NAME stream FILE.csv|-`: joint-position setpoints
//! onto the mesh's `reference/setpoints`, a file's rows at their times or
//! standard input's as they are read; the reference generator turns each
//! into a smooth reference (docs/reference.md, "Streamed setpoints").

use std::io::BufRead;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use ipc_types::{setpoint_flags, Mesh, Setpoint};

/// Where a stream's rows come from.
enum Rows {
    /// A file's rows (t, q) and their line numbers: sent at their times relative to the first.
    File(Vec<(f64, Vec<f64>)>),
    /// Standard input: each row sent as it is read (its t is not waited for).
    Stdin,
}

/// Send `source`'s rows to mesh `mesh` (of `joints` joints) as setpoints; the
/// last is marked the stream's end. Prints what was sent.
pub fn stream(mesh: &Mesh, name: &str, source: &str, joints: usize) -> anyhow::Result<()> {
    let rows = if source == "-" {
        Rows::Stdin
    } else {
        let text = std::fs::read_to_string(source).with_context(|| format!("cannot read {source}"))?;
        let (points, _) =
            nm_config::parse_csv(&text, joints).map_err(|(line, m)| anyhow::anyhow!("{source}: line {line}: {m}"))?;
        let rows: Vec<(f64, Vec<f64>)> = points.into_iter().map(|p| (p.t, p.q)).collect();
        if let Some(w) = rows.windows(2).position(|w| w[1].0 < w[0].0) {
            bail!("{source}: row {}: t goes back in time ({} after {})", w + 2, rows[w + 1].0, rows[w].0);
        }
        Rows::File(rows)
    };
    let publisher = mesh.setpoints()?.publisher_builder().create().with_context(|| {
        format!(
            "mesh {name:?}: cannot publish setpoints (at most {} streams at once)",
            ipc_types::mesh::SETPOINT_CLIENTS
        )
    })?;
    let nudge = mesh.plant_tick()?.notifier_builder().create().context("ctl: plant/tick")?;
    let mut sent = 0u64;
    let mut last: Option<(f64, Vec<f64>)> = None;
    let t0 = Instant::now();
    let mut send = |t: f64, q: &[f64], flags: u32| -> anyhow::Result<()> {
        publisher.send_copy(Setpoint::new(sent, t, q, flags)).context("ctl: reference/setpoints")?;
        // The generator takes it now, not at the gateway's next wake-up.
        let _ = nudge.notify();
        sent += 1;
        Ok(())
    };
    match rows {
        Rows::File(rows) => {
            let first = rows[0].0;
            for (t, q) in &rows {
                let due = t0 + Duration::from_secs_f64(t - first);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                if nm_runtime::stop_requested() {
                    break;
                }
                send(*t, q, 0)?;
                last = Some((*t, q.clone()));
            }
        }
        Rows::Stdin => {
            for (i, line) in std::io::stdin().lock().lines().enumerate() {
                let line = line.context("ctl stream: standard input")?;
                let row = match nm_config::parse_csv(&line, joints) {
                    Ok((points, _)) => points.into_iter().next().map(|p| (p.t, p.q)),
                    // A header, a blank line, a comment.
                    Err((_, m)) if m == "no waypoints" => None,
                    Err((_, m)) => bail!("standard input: line {}: {m}", i + 1),
                };
                if let Some((t, q)) = row {
                    send(t, &q, 0)?;
                    last = Some((t, q));
                }
                if nm_runtime::stop_requested() {
                    break;
                }
            }
        }
    }
    let Some((t, q)) = last else { bail!("{source}: no rows to stream") };
    // The last again a moment later, marked the end: the stream at rest
    // there (its velocity 0), the reference comes to rest at it.
    send(t + 1e-3, &q, setpoint_flags::END)?;
    println!(
        "stream: {} setpoints sent over {:.3} s; the reference comes to rest at {q:?}",
        sent - 1,
        t0.elapsed().as_secs_f64()
    );
    // The subscriber takes them after this process is gone only if its
    // port stays until then: a moment for the generator's next look.
    std::thread::sleep(Duration::from_millis(50));
    Ok(())
}
