//! Fault commands typed on the device's stdin, one per line.

use std::io::BufRead;
use std::sync::mpsc;

use nm_anat::Fault;

/// Parse a command line of the device's stdin: `drop`, `corrupt`, `late`,
/// `start-byte`, `trip J [upper|lower]`, `stuck J FRAMES`.
pub fn parse_command(line: &str) -> Result<Fault, String> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let joint =
        |i: usize| words.get(i).and_then(|w| w.parse::<usize>().ok()).ok_or_else(|| format!("{line:?}: which joint?"));
    match words.first().copied() {
        Some("drop") => Ok(Fault::Drop),
        Some("corrupt") => Ok(Fault::Corrupt),
        Some("late") => Ok(Fault::Late),
        Some("start-byte") => Ok(Fault::StartByte),
        Some("trip") => Ok(Fault::Trip { joint: joint(1)?, upper: words.get(2).is_none_or(|w| *w != "lower") }),
        Some("stuck") => {
            let frames = words.get(2).and_then(|w| w.parse().ok()).unwrap_or(200);
            Ok(Fault::Stuck { joint: joint(1)?, frames })
        }
        _ => {
            Err(format!("{line:?}: commands are drop, corrupt, late, start-byte, trip J [upper|lower], stuck J FRAMES"))
        }
    }
}

/// Fault commands typed on stdin, one per line (nothing when stdin is closed).
pub fn stdin_commands() -> mpsc::Receiver<Result<Fault, String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { return };
            if !line.trim().is_empty() && tx.send(parse_command(&line)).is_err() {
                return;
            }
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stdin_commands_parse() {
        assert_eq!(parse_command("trip 3"), Ok(Fault::Trip { joint: 3, upper: true }));
        assert_eq!(parse_command("trip 2 lower"), Ok(Fault::Trip { joint: 2, upper: false }));
        assert_eq!(parse_command("stuck 4 50"), Ok(Fault::Stuck { joint: 4, frames: 50 }));
        assert_eq!(parse_command(" drop "), Ok(Fault::Drop));
        assert!(parse_command("trip").unwrap_err().contains("which joint"));
        assert!(parse_command("explode").unwrap_err().contains("commands are"));
    }
}
