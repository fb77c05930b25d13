//! Warm restart: the controller's learned state in a small file per joint,
//! written now and then by a background thread (atomic rename), read back
//! by a restarted controller, refused when it is not this run's, robot's,
//! joint's or scheme's, or fails its checksum.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};

use nm_control::LearnedState;
use serde::{Deserialize, Serialize};

const FORMAT: &str = "neuromesh-snapshot";
const VERSION: u32 = 1;

/// Whose snapshot it is: everything must match for a warm start.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    pub mesh: String,
    pub robot: String,
    pub joint: u32,
    pub scheme: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Net {
    weights: Vec<f64>,
    covariance: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Body {
    nets: Vec<Net>,
    memory: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct File {
    format: String,
    version: u32,
    #[serde(flatten)]
    who: Identity,
    tick: u64,
    time: f64,
    body: Body,
    /// FNV-1a 64 over the bits of every number of the body, hex.
    checksum: String,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

fn body_of(s: &LearnedState) -> Body {
    Body {
        nets: s.nets.iter().map(|(w, p)| Net { weights: w.clone(), covariance: p.clone() }).collect(),
        memory: s.memory.clone(),
    }
}

/// Over the values' bits, not their text, so it does not depend on how JSON
/// prints a number (serde_json's `float_roundtrip` makes the values exact).
fn checksum(body: &Body) -> String {
    let mut bytes = Vec::new();
    for n in &body.nets {
        for v in n.weights.iter().chain(&n.covariance) {
            bytes.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        bytes.push(0xff);
    }
    for v in &body.memory {
        bytes.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    format!("{:016x}", fnv1a(&bytes))
}

/// The snapshot file of a joint in `dir`.
pub fn path(dir: &Path, joint: u32) -> PathBuf {
    dir.join(format!("joint-{joint}.snapshot.json"))
}

/// Serialize a snapshot (exposed for tests that plant bad files).
pub fn encode(who: &Identity, tick: u64, time: f64, s: &LearnedState) -> String {
    let body = body_of(s);
    let file =
        File { format: FORMAT.into(), version: VERSION, who: who.clone(), tick, time, checksum: checksum(&body), body };
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// Why a snapshot file was refused; every variant names the file.
#[derive(Debug)]
pub enum SnapshotError {
    /// The file cannot be read.
    Read { path: PathBuf, error: std::io::Error },
    /// Not a snapshot file's JSON (e.g. truncated).
    Corrupt { path: PathBuf, error: serde_json::Error },
    /// Another format or version of the file.
    Format { path: PathBuf, format: String, version: u32 },
    /// The snapshot of another mesh, robot, joint or scheme (`found`).
    NotOurs { path: PathBuf, found: Identity },
    /// The numbers do not match the checksum (a damaged file).
    Checksum { path: PathBuf },
}

impl std::fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Read { path, error } => write!(f, "cannot read {}: {error}", path.display()),
            Self::Corrupt { path, error } => write!(f, "{} is corrupt: {error}", path.display()),
            Self::Format { path, format, version } => {
                write!(f, "{}: format {format} version {version}, expected {FORMAT} version {VERSION}", path.display())
            }
            Self::NotOurs { path, found: w } => {
                write!(
                    f,
                    "{}: it is of mesh {} robot {} joint {} scheme {}, not this one's",
                    path.display(),
                    w.mesh,
                    w.robot,
                    w.joint,
                    w.scheme
                )
            }
            Self::Checksum { path } => write!(f, "{}: checksum mismatch (damaged file)", path.display()),
        }
    }
}

// The I/O and JSON errors are part of the message, not a `source`.
impl std::error::Error for SnapshotError {}

/// Read and check the snapshot at `path` for `who`: the learned state and its tick, or why not.
pub fn load(path: &Path, who: &Identity, scheme: &str) -> Result<(LearnedState, u64, f64), SnapshotError> {
    let path_buf = || path.to_path_buf();
    let text = std::fs::read_to_string(path).map_err(|error| SnapshotError::Read { path: path_buf(), error })?;
    let f: File = serde_json::from_str(&text).map_err(|error| SnapshotError::Corrupt { path: path_buf(), error })?;
    if f.format != FORMAT || f.version != VERSION {
        return Err(SnapshotError::Format { path: path_buf(), format: f.format, version: f.version });
    }
    if f.who != *who {
        return Err(SnapshotError::NotOurs { path: path_buf(), found: f.who });
    }
    if f.checksum != checksum(&f.body) {
        return Err(SnapshotError::Checksum { path: path_buf() });
    }
    let state = LearnedState {
        scheme: scheme.to_string(),
        nets: f.body.nets.into_iter().map(|n| (n.weights, n.covariance)).collect(),
        memory: f.body.memory,
    };
    Ok((state, f.tick, f.time))
}

/// Writes snapshots off the control loop: the loop hands over a state and
/// goes on; if the writer is still busy with the previous one, this one is
/// skipped (the next comes soon).
pub struct Writer {
    tx: SyncSender<(u64, f64, LearnedState)>,
}

impl Writer {
    pub fn start(dir: PathBuf, who: Identity) -> std::io::Result<Self> {
        std::fs::create_dir_all(&dir)?;
        let (tx, rx) = sync_channel::<(u64, f64, LearnedState)>(1);
        let file = path(&dir, who.joint);
        std::thread::Builder::new().name("snapshots".into()).spawn(move || {
            for (tick, time, state) in rx {
                let tmp = file.with_extension("tmp");
                let body = encode(&who, tick, time, &state);
                if let Err(e) = std::fs::write(&tmp, body).and_then(|_| std::fs::rename(&tmp, &file)) {
                    eprintln!("joint {}: cannot write snapshot {}: {e}", who.joint, file.display());
                }
            }
        })?;
        Ok(Self { tx })
    }

    /// Queue a snapshot; false if the writer was busy (skipped) or gone.
    pub fn offer(&self, tick: u64, time: f64, state: LearnedState) -> bool {
        !matches!(self.tx.try_send((tick, time, state)), Err(TrySendError::Full(_) | TrySendError::Disconnected(_)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn who() -> Identity {
        Identity { mesh: "m".into(), robot: "pa10".into(), joint: 3, scheme: "dnbc".into() }
    }

    fn state() -> LearnedState {
        // Values that need all 17 digits to round-trip.
        let w = vec![0.1 + 0.2, 2.0, -1.0 / 3.0, 1e-300 * 1.2345678901234567];
        LearnedState { scheme: "dnbc".into(), nets: vec![(w, vec![1.0, 0.0, 0.0, 1.0])], memory: vec![0.5] }
    }

    #[test]
    fn a_snapshot_round_trips_and_every_mismatch_is_refused() {
        let dir = std::env::temp_dir().join(format!("nm-snap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = path(&dir, 3);
        std::fs::write(&p, encode(&who(), 400, 1.0, &state())).unwrap();
        let (s, tick, _) = load(&p, &who(), "dnbc").unwrap();
        assert_eq!((s, tick), (state(), 400));
        for (field, other) in [("mesh", "other"), ("robot", "anat"), ("scheme", "dnbs")] {
            let mut w = who();
            match field {
                "mesh" => w.mesh = other.into(),
                "robot" => w.robot = other.into(),
                _ => w.scheme = other.into(),
            }
            let e = load(&p, &w, "dnbc").unwrap_err().to_string();
            assert!(e.contains("not this one's"), "{field}: {e}");
        }
        let wrong_joint = Identity { joint: 4, ..who() };
        assert!(load(&p, &wrong_joint, "dnbc").is_err());
        // A flipped digit in a weight: the checksum catches it.
        let text = std::fs::read_to_string(&p).unwrap().replacen("2.0", "3.0", 1);
        std::fs::write(&p, text).unwrap();
        assert!(load(&p, &who(), "dnbc").unwrap_err().to_string().contains("checksum"));
        // Truncated: corrupt.
        std::fs::write(&p, "{\"format\": \"neuromesh-snap").unwrap();
        assert!(load(&p, &who(), "dnbc").unwrap_err().to_string().contains("corrupt"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
