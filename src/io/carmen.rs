//! CARMEN logs (the format of the Radish and Freiburg datasets): `FLASER`, `ROBOTLASER1` and `ODOM`
//! lines, plain or gzip-compressed. Other message types (`PARAM`, `NEFF`, `SYNC`, …) are skipped.
//!
//! - `FLASER n r₁…rₙ x y θ odom_x odom_y odom_θ ipc_timestamp host logger_timestamp`: a front laser
//!   with beams spread evenly over 180°, beam i at −90° + i·180°/n; (x, y, θ) is the laser's pose.
//! - `ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r₁…rₙ m
//!   e₁…eₘ laser_x laser_y laser_θ robot_x robot_y robot_θ tv rv forward_safety side_safety
//!   turn_axis ipc_timestamp host logger_timestamp`.
//! - `ODOM x y θ tv rv accel ipc_timestamp host logger_timestamp`.

use super::limits::{Capped, ReadLimits, lines_within};
use crate::error::{Error, Result};
use crate::pose::{Pose2, pose};
use std::io::BufRead;
use std::path::Path;

/// The maximum range of a FLASER line's laser, which the line does not give (m): a SICK LMS
/// writes 81.83 m for a beam that met nothing.
pub const FLASER_MAX_RANGE_M: f32 = 81.8;

/// How far a laser line's time may go back before the log is refused (s).
pub const TIME_JITTER_S: f64 = 1.0;

/// A laser scan of the log. Its beam geometry and ranges are single precision, as a ROS
/// `LaserScan` carries them: a log and the same log recorded as a bag are then one input bit for
/// bit, and no closure decision of the SLAM can tip on the difference. Logs write ranges to the
/// millimetre and angles to six digits at most, which single precision holds.
#[derive(Debug, Clone, PartialEq)]
pub struct CarmenScan {
    /// Line number in the log (from 1).
    pub line: usize,
    /// `ipc_timestamp` (s).
    pub time: f64,
    /// The laser's pose as logged.
    pub laser_pose: Pose2,
    /// Bearing of the first beam (rad).
    pub first_bearing: f32,
    /// Angle between beams (rad).
    pub increment: f32,
    /// The sensor's maximum range, when the line gives it (ROBOTLASER1).
    pub max_range: Option<f32>,
    /// Ranges (m).
    pub ranges: Vec<f32>,
}

/// What a log holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CarmenLog {
    /// Laser scans in log order.
    pub scans: Vec<CarmenScan>,
    /// `ODOM` lines read (their poses are not needed: the laser lines carry theirs).
    pub odometry_lines: usize,
}

/// Opens `path`, unzipping it when it starts with the gzip magic number, within the default
/// [`ReadLimits`].
pub fn open_maybe_gzip(path: &Path) -> Result<Box<dyn BufRead>> {
    open_maybe_gzip_within(path, ReadLimits::default().max_bytes)
}

/// [`open_maybe_gzip`], failing at a read once more than `max_bytes` have come out (of the file,
/// or of the decompressor: a small gzip file can expand without end).
pub fn open_maybe_gzip_within(path: &Path, max_bytes: u64) -> Result<Box<dyn BufRead>> {
    let file = std::fs::File::open(path)
        .map_err(|e| Error::bad_input(path, format!("cannot read: {e}")))?;
    maybe_gunzip(std::io::BufReader::new(file), max_bytes)
        .map_err(|e| Error::bad_input(path, format!("cannot read: {e}")))
}

/// `input`, unzipped when it starts with the gzip magic number, failing at a read once more than
/// `max_bytes` have come out.
pub fn maybe_gunzip<'a>(
    mut input: impl BufRead + 'a,
    max_bytes: u64,
) -> std::io::Result<Box<dyn BufRead + 'a>> {
    let gzip = input.fill_buf()?.starts_with(&[0x1f, 0x8b]);
    Ok(if gzip {
        Box::new(std::io::BufReader::new(Capped::new(
            flate2::bufread::MultiGzDecoder::new(input),
            max_bytes,
        )))
    } else {
        Box::new(std::io::BufReader::new(Capped::new(input, max_bytes)))
    })
}

/// Parses a CARMEN log from `input`; `path` names it in errors, which give the line number.
pub fn parse(path: &Path, input: impl BufRead) -> Result<CarmenLog> {
    parse_within(path, input, ReadLimits::default().max_line_bytes)
}

/// [`parse`], refusing a line longer than `max_line_bytes`.
pub fn parse_within(path: &Path, input: impl BufRead, max_line_bytes: usize) -> Result<CarmenLog> {
    let mut log = CarmenLog::default();
    let mut last_time = f64::NEG_INFINITY;
    for (k, line) in lines_within(input, max_line_bytes).enumerate() {
        let n = k + 1;
        let bad = |m: String| Error::bad_input(path, format!("line {n}: {m}"));
        let line = line.map_err(|e| bad(format!("{e} (not a text log?)")))?;
        let f: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize, what: &str| -> Result<f64> {
            let s = f.get(i).ok_or_else(|| bad(format!("missing {what}")))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{what} `{s}` is not a finite number")))
        };
        let count = |i: usize, what: &str| -> Result<usize> {
            let v = num(i, what)?;
            if v < 0.0 || v.fract() != 0.0 || v > 1e6 {
                return Err(bad(format!("{what} `{v}` is not a count")));
            }
            Ok(v as usize)
        };
        let ranges = |from: usize, n: usize| -> Result<Vec<f32>> {
            (0..n)
                .map(|i| {
                    let r = num(from + i, "range")?;
                    if r < 0.0 {
                        return Err(bad(format!("range {r} is negative")));
                    }
                    Ok(r as f32)
                })
                .collect()
        };
        let scan = match f.first().copied() {
            Some("FLASER") => {
                let beams = count(1, "beam count")?;
                if beams == 0 {
                    return Err(bad("a laser line with no beams".into()));
                }
                let p = 2 + beams;
                if f.len() != p + 9 {
                    return Err(bad(format!(
                        "FLASER with {beams} beams has {} fields, expected {}",
                        f.len(),
                        p + 9
                    )));
                }
                let increment = (std::f64::consts::PI / beams as f64) as f32;
                Some(CarmenScan {
                    line: n,
                    time: num(p + 6, "ipc_timestamp")?,
                    laser_pose: pose(num(p, "x")?, num(p + 1, "y")?, num(p + 2, "theta")?),
                    first_bearing: -std::f32::consts::FRAC_PI_2,
                    increment,
                    max_range: None,
                    ranges: ranges(2, beams)?,
                })
            }
            Some("ROBOTLASER1") => {
                let beams = count(8, "beam count")?;
                if beams == 0 {
                    return Err(bad("a laser line with no beams".into()));
                }
                let remissions = count(9 + beams, "remission count")?;
                let p = 10 + beams + remissions;
                if f.len() != p + 14 {
                    return Err(bad(format!(
                        "ROBOTLASER1 with {beams} beams and {remissions} remissions has {} fields, expected {}",
                        f.len(),
                        p + 14
                    )));
                }
                Some(CarmenScan {
                    line: n,
                    time: num(p + 11, "ipc_timestamp")?,
                    laser_pose: pose(
                        num(p, "laser x")?,
                        num(p + 1, "laser y")?,
                        num(p + 2, "laser theta")?,
                    ),
                    first_bearing: num(2, "start angle")? as f32,
                    increment: num(4, "angular resolution")? as f32,
                    max_range: Some(num(5, "maximum range")? as f32),
                    ranges: ranges(9, beams)?,
                })
            }
            Some("ODOM") => {
                if f.len() != 10 {
                    return Err(bad(format!("ODOM has {} fields, expected 10", f.len())));
                }
                for (i, what) in [(1, "x"), (2, "y"), (3, "theta"), (7, "ipc_timestamp")] {
                    num(i, what)?;
                }
                log.odometry_lines += 1;
                None
            }
            _ => None,
        };
        if let Some(s) = scan {
            // Real logs carry IPC stamps from several processes, which can be out of order by a
            // fraction of a second (the Intel log has four); a larger step back is a broken log.
            if s.time < last_time - TIME_JITTER_S {
                return Err(bad(format!(
                    "time {} goes back (previous laser line at {last_time})",
                    s.time
                )));
            }
            last_time = last_time.max(s.time);
            log.scans.push(s);
        }
    }
    Ok(log)
}

/// Reads the CARMEN log at `path` (plain or gzip).
pub fn read(path: &Path) -> Result<CarmenLog> {
    parse(path, open_maybe_gzip(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<CarmenLog> {
        parse(Path::new("t.log"), s.as_bytes())
    }

    #[test]
    fn reads_flaser_robotlaser_and_odom() {
        let log = parse_str(
            "# comment\nPARAM a b c d\nODOM 0 0 0 0 0 0 0.1 h 0.1\n\
             FLASER 4 1 2 3 81.83 0.5 0.25 0.1 0.5 0.25 0.1 1.5 h 1.5\n\
             ROBOTLASER1 0 -1.5 3.0 1.0 30 0.01 0 3 1 2 3 0 0.1 0.2 0.3 0 0 0 0 0 0 0 0 2.0 h 2.0\n",
        )
        .unwrap();
        assert_eq!(log.odometry_lines, 1);
        assert_eq!(log.scans.len(), 2);
        let f = &log.scans[0];
        assert_eq!(f.ranges, vec![1.0, 2.0, 3.0, 81.83]);
        assert_eq!(f.time, 1.5);
        assert_eq!(f.increment, std::f32::consts::FRAC_PI_4);
        let r = &log.scans[1];
        assert_eq!(
            (r.first_bearing, r.increment, r.max_range),
            (-1.5, 1.0, Some(30.0))
        );
        assert!((r.laser_pose.translation.x - 0.1).abs() < 1e-12);
    }

    #[test]
    fn malformed_lines_name_their_line() {
        let cases = [
            ("ODOM 0 0\n", "line 1: ODOM has 3 fields"),
            ("\nFLASER 3 1 2 x 0 0 0 0 0 0 1 h 1\n", "line 2: range `x`"),
            ("FLASER 3 1 2 3 0 0 0 0 0 0 1 h\n", "expected 14"),
            (
                "FLASER 1 1 0 0 0 0 0 0 5 h 5\nFLASER 1 1 0 0 0 0 0 0 4.5 h 4.5\nFLASER 1 1 0 0 0 0 0 0 3.9 h 3.9\n",
                "line 3: time 3.9 goes back",
            ),
            ("FLASER -2 1\n", "is not a count"),
        ];
        for (text, expected) in cases {
            let e = parse_str(text).unwrap_err().to_string();
            assert!(e.contains(expected) && e.contains("t.log"), "{e}");
        }
    }

    #[test]
    fn reads_the_shared_intel_log_compressed() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/laser/intel-corrected.log.gz");
        if !p.exists() {
            return;
        }
        let log = read(&p).unwrap();
        assert_eq!(log.scans.len(), 910);
        assert!(log.scans.iter().all(|s| s.ranges.len() == 180));
        assert!(log.odometry_lines > 10_000);
    }
}
