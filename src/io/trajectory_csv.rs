//! `trajectory.csv`: one SLAM pose per scan, `timestamp,x,y,theta` (s, m, m, rad, map frame).

use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomically;
use crate::pose::xy_theta;
use crate::slam::TrajectoryPoint;
use std::fmt::Write;
use std::path::Path;

/// The header line.
pub const HEADER: &str = "timestamp,x,y,theta";

/// The file's text.
pub fn to_csv(points: &[TrajectoryPoint]) -> String {
    let mut s = String::with_capacity(48 * (points.len() + 1));
    s.push_str(HEADER);
    s.push('\n');
    for p in points {
        let (x, y, th) = xy_theta(&p.pose);
        writeln!(s, "{:.6},{x:.6},{y:.6},{th:.6}", p.time).expect("writing to a String");
    }
    s
}

/// Writes `points` to `path` atomically.
pub fn write(path: &Path, points: &[TrajectoryPoint]) -> Result<()> {
    write_file_atomically(path, to_csv(points).as_bytes())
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
