//! The PID baseline compare tunes itself: every joint on PID from its rough
//! inertia (`kp = m wn²`, `kd = 2 m wn`, `ki = m wn³/10`, damping 1), its
//! bandwidth wn per joint on the grid 200·√2^i rad/s (200: the shipped
//! `two_dof_pid.toml`'s) from about 4 rad/s up to wn T = 0.75, chosen by a
//! sweep: the lowest geometric-mean MSE over the joints among the
//! bandwidths inside the effort rule on every joint. The sweep is coarse to
//! fine — one wn for all joints on every other grid point, then coordinate
//! descent over the joints one grid step at a time (each joint's wn up or
//! down while that improves), passes over the joints until none moves
//! (docs/pid.md, "`neuromesh compare`").

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nm_config::{Launch, PidSection, Scheme};

use super::conditions;
use super::runner::{mean_log_mse, par_map, Outcome, Runner};

/// The grid's anchor, rad/s: the shipped launch/two_dof_pid.toml's bandwidth.
const ANCHOR: f64 = 200.0;
/// The grid's lowest point: ANCHOR / √2^11 = 4.4 rad/s.
const LOWEST: i32 = -11;
/// The fastest bandwidth swept: wn T at most this.
const MAX_WN_T: f64 = 0.75;
/// Coordinate-descent passes over the joints at most.
const MAX_PASSES: usize = 4;

/// The bandwidths a joint may get, rad/s, ascending: 200·√2^i, i ≥ −11, wn T ≤ 0.75.
pub(super) fn grid(period: f64) -> Vec<f64> {
    (LOWEST..40).map(|i| ANCHOR * 2f64.sqrt().powi(i)).take_while(|wn| wn * period <= MAX_WN_T).collect()
}

/// The compared launch file with every joint on PID, and the grid.
#[derive(Debug, Clone)]
pub(super) struct Pid {
    base: Launch,
    pub grid: Vec<f64>,
}

impl Pid {
    /// Every joint of `launch` on PID, on the rough inertia (and measurement
    /// box) of the joint's own scheme's section — or of any section with one.
    pub(super) fn new(launch: &Launch) -> anyhow::Result<Self> {
        let mut base = launch.clone();
        for (j, js) in base.joint.iter_mut().enumerate() {
            let v = serde_json::to_value(&*js)?;
            let has = |s: &serde_json::Value| s.get("inertia").and_then(|i| i.as_f64()).is_some();
            let section = v
                .get(js.scheme.name())
                .filter(|s| has(s))
                .or_else(|| v.as_object().and_then(|o| o.values().find(|s| has(s))))
                .with_context(|| format!("joint {}: no gains section to take its rough inertia from", j + 1))?;
            let get = |k: &str| section.get(k).and_then(|x| x.as_f64());
            js.scheme = Scheme::Pid;
            js.pid = Some(PidSection {
                inertia: get("inertia").unwrap_or_default(),
                bandwidth: Some(ANCHOR),
                damping: Some(1.0),
                kp: None,
                ki: None,
                kd: None,
                feedforward: false,
                max_abs_q: get("max_abs_q").unwrap_or(10.0),
                max_abs_dq: get("max_abs_dq").unwrap_or(50.0),
            });
        }
        let grid = grid(base.run.period);
        anyhow::ensure!(!grid.is_empty(), "no PID bandwidth to sweep at T = {} s", base.run.period);
        Ok(Self { base, grid })
    }

    /// The launch file with joint j at bandwidth `grid[idx[j]]`, under `cond`.
    pub(super) fn at(&self, idx: &[usize], cond: &str) -> anyhow::Result<Launch> {
        let mut l = self.base.clone();
        for (js, &i) in l.joint.iter_mut().zip(idx) {
            if let Some(p) = &mut js.pid {
                p.bandwidth = Some(self.grid[i]);
            }
        }
        conditions::apply(&l, cond)
    }

    /// The bandwidths of `idx`, rad/s.
    pub(super) fn wn(&self, idx: &[usize]) -> Vec<f64> {
        idx.iter().map(|&i| self.grid[i]).collect()
    }
}

/// One run of the PID at one bandwidth per joint.
#[derive(Debug, Clone)]
pub(super) struct Point {
    pub idx: Vec<usize>,
    pub out: Outcome,
    pub dir: PathBuf,
    /// Made by the sweep in its own directory (removed unless chosen).
    owned: bool,
}

impl Point {
    /// A run made outside a sweep (its directory is kept).
    pub(super) fn kept(idx: Vec<usize>, out: Outcome, dir: PathBuf) -> Self {
        Self { idx, out, dir, owned: false }
    }

    fn score(&self) -> f64 {
        mean_log_mse(&self.out.joints)
    }
}

/// What a sweep found.
#[derive(Debug, Clone)]
pub(super) struct Swept {
    /// The chosen bandwidths' run: the best inside the effort rule, or,
    /// with none inside, the lowest common bandwidth swept.
    pub best: Point,
    /// Whether any bandwidths swept were inside the effort rule.
    pub found: bool,
    /// Runs the sweep made (a seed given to it not counted).
    pub runs: usize,
}

struct Search<'a> {
    runner: &'a Runner,
    pid: &'a Pid,
    cond: &'a str,
    work: PathBuf,
    threads: usize,
    tried: HashMap<Vec<usize>, ()>,
    runs: usize,
    best: Option<Point>,
    /// The fallback with nothing inside the rule (the lowest common
    /// bandwidth, or the seed): kept on disk until the end.
    fallback: Option<Point>,
}

impl Search<'_> {
    /// Run the points not tried yet, in parallel.
    fn eval(&mut self, idx: Vec<Vec<usize>>) -> anyhow::Result<Vec<Point>> {
        let todo: Vec<(Vec<usize>, PathBuf)> = idx
            .into_iter()
            .filter(|i| self.tried.insert(i.clone(), ()).is_none())
            .map(|i| {
                self.runs += 1;
                (i, self.work.join(self.runs.to_string()))
            })
            .collect();
        par_map(self.threads, &todo, |(i, dir)| {
            let out = self.runner.run(&self.pid.at(i, self.cond)?, dir);
            Ok(Point { idx: i.clone(), out, dir: dir.clone(), owned: true })
        })
    }

    /// Keep `p` if it is inside the rule and better than the best so far.
    fn offer(&mut self, p: Point) -> bool {
        let better = p.out.inside() && self.best.as_ref().is_none_or(|b| p.score() < b.score());
        let dropped = if better { self.best.replace(p) } else { Some(p) };
        let fallback = self.fallback.as_ref().map(|f| &f.dir);
        if let Some(d) = dropped.filter(|d| d.owned && Some(&d.dir) != fallback) {
            let _ = std::fs::remove_dir_all(&d.dir);
        }
        better
    }
}

/// Sweep the PID's bandwidths under `cond`, starting from `seed` (a run
/// already made, e.g. the gains tuned on the nominal plant) if given; the
/// runs in `work`, the chosen one moved to `keep` (unless it is the seed).
pub(super) fn sweep(
    runner: &Runner,
    pid: &Pid,
    cond: &str,
    seed: Option<Point>,
    work: &Path,
    keep: &Path,
    threads: usize,
) -> anyhow::Result<Swept> {
    let n = pid.base.joint.len();
    let _ = std::fs::remove_dir_all(work);
    let mut s = Search {
        runner,
        pid,
        cond,
        work: work.into(),
        threads,
        tried: HashMap::new(),
        runs: 0,
        best: None,
        fallback: None,
    };
    if let Some(seed) = seed {
        s.tried.insert(seed.idx.clone(), ());
        s.fallback = Some(seed.clone());
        s.offer(seed);
    }
    // Coarse: one bandwidth for every joint, every other grid point (the anchor's).
    let anchor = (-LOWEST) as usize;
    let coarse: Vec<Vec<usize>> =
        (0..pid.grid.len()).filter(|i| i.abs_diff(anchor) % 2 == 0).map(|i| vec![i; n]).collect();
    let lowest = coarse.first().cloned();
    for p in s.eval(coarse)? {
        if Some(&p.idx) == lowest.as_ref() {
            s.fallback = Some(p.clone());
        }
        s.offer(p);
    }
    // Fine: each joint's bandwidth a grid step up or down while that improves.
    if s.best.is_some() {
        for _ in 0..MAX_PASSES {
            let mut moved = false;
            for j in 0..n {
                let step = |idx: &[usize], d: isize| {
                    let i = idx[j].checked_add_signed(d).filter(|&i| i < pid.grid.len())?;
                    let mut next = idx.to_vec();
                    next[j] = i;
                    Some(next)
                };
                let here = s.best.as_ref().expect("a best point").idx.clone();
                let probes: Vec<(isize, Vec<usize>)> =
                    [-1, 1].into_iter().filter_map(|d| step(&here, d).map(|i| (d, i))).collect();
                let points = s.eval(probes.iter().map(|(_, i)| i.clone()).collect())?;
                let mut dir = None;
                for p in points {
                    let d = probes.iter().find(|(_, i)| *i == p.idx).map(|(d, _)| *d);
                    if s.offer(p) {
                        dir = d;
                    }
                }
                let Some(d) = dir else { continue };
                moved = true;
                while let Some(next) = step(&s.best.as_ref().expect("a best point").idx, d) {
                    let Some(p) = s.eval(vec![next])?.pop() else { break };
                    if !s.offer(p) {
                        break;
                    }
                }
            }
            if !moved {
                break;
            }
        }
    }
    let found = s.best.is_some();
    let mut best =
        s.best.take().or(s.fallback.take()).with_context(|| format!("the PID sweep under {cond} ran nothing"))?;
    if best.owned {
        let _ = std::fs::remove_dir_all(keep);
        std::fs::rename(&best.dir, keep)
            .with_context(|| format!("cannot move {} to {}", best.dir.display(), keep.display()))?;
        best.dir = keep.into();
        best.owned = false;
    }
    let _ = std::fs::remove_dir_all(work);
    Ok(Swept { best, found, runs: s.runs })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_grid_holds_the_shipped_bandwidth_and_stops_at_wn_t_0_75() {
        let g = super::grid(0.0025);
        assert!(g.iter().any(|&wn| (wn - 200.0).abs() < 1e-9), "{g:?}");
        assert!(g[0] > 4.0 && g[0] < 5.0 && *g.last().unwrap() * 0.0025 <= 0.75, "{g:?}");
        assert!(g.windows(2).all(|w| (w[1] / w[0] - 2f64.sqrt()).abs() < 1e-12));
        assert_eq!(super::grid(0.001).len(), g.len() + 2);
    }
}
