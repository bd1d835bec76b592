//! `trajectory.csv`: one SLAM pose per scan, `timestamp,x,y,theta` (s, m, m, rad, map frame).

use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomically;
use crate::pose::{Pose2, xy_theta};
use std::fmt::Write;
use std::path::Path;

/// The header line.
pub const HEADER: &str = "timestamp,x,y,theta";

/// The file's text for (timestamp, pose) rows.
pub fn to_csv<'a>(rows: impl IntoIterator<Item = (f64, &'a Pose2)>) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for (time, pose) in rows {
        let (x, y, th) = xy_theta(pose);
        writeln!(s, "{time:.6},{x:.6},{y:.6},{th:.6}").expect("writing to a String");
    }
    s
}

/// Writes (timestamp, pose) rows to `path` atomically.
pub fn write<'a>(path: &Path, rows: impl IntoIterator<Item = (f64, &'a Pose2)>) -> Result<()> {
    write_file_atomically(path, to_csv(rows).as_bytes())
}

/// Reads a trajectory file back: (timestamp, x, y, θ) rows.
pub fn read(path: &Path) -> Result<Vec<(f64, f64, f64, f64)>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::bad_input(path, format!("cannot read trajectory: {e}")))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == HEADER => {}
        _ => {
            return Err(Error::bad_input(
                path,
                format!("line 1: expected `{HEADER}`"),
            ));
        }
    }
    lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| {
            let v: Vec<f64> = l
                .split(',')
                .map(|f| f.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|e| Error::bad_input(path, format!("line {}: {e}", k + 1)))?;
            match v[..] {
                [t, x, y, th] if v.iter().all(|f| f.is_finite()) => Ok((t, x, y, th)),
                _ => Err(Error::bad_input(
                    path,
                    format!("line {}: expected 4 finite numbers", k + 1),
                )),
            }
        })
        .collect()
}
