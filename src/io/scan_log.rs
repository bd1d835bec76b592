//! The scan log written by `mrmap run` (`scans.log`): plain text, one record per line, replayable
//! without the simulator. Everything a robot's SLAM may use is in it, and nothing of the truth.
//!
//! ```text
//! # mrmap scan log 1
//! LIDAR <robot> <beams> <first_bearing_rad> <increment_rad> <max_range_m> [<mount_x_m> <mount_y_m> <mount_theta_rad>]
//! SCAN <robot> <time_s> <odom_x> <odom_y> <odom_theta> <range_0> … <range_{beams-1}>
//! DETECT <robot> <time_s> <teammate> <range_m> <bearing_rad> <heading_rad> <radius_m>
//! ```
//! `LIDAR` lines come first, one per robot; a laser mounted off the robot's centre adds its pose on
//! the robot. Bearings are relative to the robot's heading,
//! counter-clockwise; ranges are metres with millimetre precision, `-` for no return. Odometry is
//! in the robot's own odometry frame (metres, radians). `DETECT` lines follow their robot's `SCAN`,
//! one per teammate its fiducial detector saw at that time (relative to the robot's heading).

use super::limits::{Capped, ReadLimits, lines_within};
use crate::error::{Error, Result};
use crate::pose::{Pose2, pose, xy_theta};
use crate::sensing::ScanReading;
use std::io::{BufRead, Write};
use std::path::Path;

/// First line of every scan log.
pub const HEADER: &str = "# mrmap scan log 1";

/// A laser as described in a log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLidar {
    /// Robot name.
    pub robot: String,
    /// Beams per scan.
    pub beams: usize,
    /// Bearing of beam 0 relative to the heading (rad).
    pub first_bearing: f64,
    /// Angle between consecutive beams (rad).
    pub increment: f64,
    /// Largest range (m).
    pub max_range: f64,
    /// The laser's pose on the robot: x, y (m), heading (rad).
    pub mount: [f64; 3],
}

/// A scan as read back from a log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogScan {
    /// Index into the log's lidars.
    pub robot: usize,
    /// Time (s).
    pub time: f64,
    /// Odometry pose.
    pub odometry: Pose2,
    /// Ranges (m); `f32::INFINITY` for no return.
    pub ranges: Vec<f32>,
}

/// A teammate sighting as read back from a log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogDetection {
    /// Index into the log's lidars of the robot that saw.
    pub robot: usize,
    /// Time (s).
    pub time: f64,
    /// Index into the log's lidars of the robot seen.
    pub teammate: usize,
    /// Range (m), bearing and relative heading (rad), radius (m).
    pub range: f64,
    /// See `range`.
    pub bearing: f64,
    /// See `range`.
    pub heading: f64,
    /// See `range`.
    pub radius: f64,
}

/// A whole log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScanLog {
    /// One laser per robot.
    pub lidars: Vec<LogLidar>,
    /// The scans in time order.
    pub scans: Vec<LogScan>,
    /// The teammate sightings in time order.
    pub detections: Vec<LogDetection>,
}

/// Writes the header and the `LIDAR` lines.
pub fn write_header(out: &mut impl Write, lidars: &[LogLidar]) -> std::io::Result<()> {
    writeln!(out, "{HEADER}")?;
    for l in lidars {
        write!(
            out,
            "LIDAR {} {} {:.9} {:.9} {:.4}",
            l.robot, l.beams, l.first_bearing, l.increment, l.max_range
        )?;
        if l.mount != [0.0; 3] {
            write!(
                out,
                " {:.6} {:.6} {:.9}",
                l.mount[0], l.mount[1], l.mount[2]
            )?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Writes one `SCAN` line and its `DETECT` lines; `names` are the robots' names by index.
pub fn write_scan(
    out: &mut impl Write,
    names: &[String],
    reading: &ScanReading,
) -> std::io::Result<()> {
    let robot_name = &names[reading.robot];
    let (x, y, t) = xy_theta(&reading.odometry);
    write!(
        out,
        "SCAN {robot_name} {:.4} {x:.6} {y:.6} {t:.6}",
        reading.time
    )?;
    // Millimetres as integers: the same digits as `{:.3}`, without float formatting's cost.
    let mut line = Vec::with_capacity(reading.ranges.len() * 7 + 1);
    for r in &reading.ranges {
        line.push(b' ');
        if r.is_finite() {
            push_millimetres(&mut line, (f64::from(*r) * 1000.0).round() as u64);
        } else {
            line.push(b'-');
        }
    }
    line.push(b'\n');
    out.write_all(&line)?;
    for d in &reading.detections {
        writeln!(
            out,
            "DETECT {robot_name} {:.4} {} {:.4} {:.6} {:.6} {:.4}",
            reading.time, names[d.teammate], d.range, d.bearing, d.heading, d.radius
        )?;
    }
    Ok(())
}

/// Appends `mm / 1000` with three decimals.
fn push_millimetres(line: &mut Vec<u8>, mm: u64) {
    let mut digits = [0u8; 20];
    let mut n = 0;
    let mut v = mm;
    while n < 4 || v > 0 {
        digits[n] = b'0' + (v % 10) as u8;
        v /= 10;
        n += 1;
    }
    for k in (0..n).rev() {
        line.push(digits[k]);
        if k == 3 {
            line.push(b'.');
        }
    }
}

/// Reads a scan log, with an error naming the line of any malformed record, within the default
/// [`ReadLimits`].
pub fn read(path: &Path) -> Result<ScanLog> {
    let file = std::fs::File::open(path)
        .map_err(|e| Error::bad_input(path, format!("cannot read scan log: {e}")))?;
    parse(
        path,
        std::io::BufReader::new(Capped::new(file, ReadLimits::default().max_bytes)),
    )
}

/// Parses a scan log from `input`; `path` names it in errors.
pub fn parse(path: &Path, input: impl BufRead) -> Result<ScanLog> {
    parse_within(path, input, ReadLimits::default().max_line_bytes)
}

/// [`parse`], refusing a line longer than `max_line_bytes`.
pub fn parse_within(path: &Path, input: impl BufRead, max_line_bytes: usize) -> Result<ScanLog> {
    let mut log = ScanLog::default();
    let mut last_time = f64::NEG_INFINITY;
    for (k, line) in lines_within(input, max_line_bytes).enumerate() {
        let n = k + 1;
        let bad = |m: String| Error::bad_input(path, format!("line {n}: {m}"));
        let line = line.map_err(|e| bad(e.to_string()))?;
        if k == 0 && line.trim() != HEADER {
            return Err(bad(format!("not an mrmap scan log (expected `{HEADER}`)")));
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        let number = |i: usize, what: &str| -> Result<f64> {
            let s = fields
                .get(i)
                .ok_or_else(|| bad(format!("missing {what}")))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{what} `{s}` is not a finite number")))
        };
        match fields.first() {
            None => {}
            Some(t) if t.starts_with('#') => {}
            Some(&"LIDAR") => {
                if !log.scans.is_empty() {
                    return Err(bad("LIDAR lines must come before the first SCAN".into()));
                }
                let robot = fields
                    .get(1)
                    .ok_or_else(|| bad("missing robot name".into()))?
                    .to_string();
                let beams = number(2, "beam count")?;
                if beams < 1.0 || beams.fract() != 0.0 {
                    return Err(bad(format!("beam count {beams} is not a positive integer")));
                }
                log.lidars.push(LogLidar {
                    robot,
                    beams: beams as usize,
                    first_bearing: number(3, "first bearing")?,
                    increment: number(4, "increment")?,
                    max_range: number(5, "max range")?,
                    mount: match fields.len() {
                        6 => [0.0; 3],
                        9 => [
                            number(6, "mount x")?,
                            number(7, "mount y")?,
                            number(8, "mount heading")?,
                        ],
                        n => {
                            return Err(bad(format!(
                                "a LIDAR line has 6 fields, or 9 with the mount; found {n}"
                            )));
                        }
                    },
                });
            }
            Some(&"SCAN") => {
                let name = fields
                    .get(1)
                    .ok_or_else(|| bad("missing robot name".into()))?;
                let robot = log
                    .lidars
                    .iter()
                    .position(|l| l.robot == *name)
                    .ok_or_else(|| bad(format!("robot `{name}` has no LIDAR line")))?;
                let time = number(2, "time")?;
                if time < last_time {
                    return Err(bad(format!(
                        "time {time} goes back (previous scan at {last_time})"
                    )));
                }
                last_time = time;
                let odometry = pose(
                    number(3, "odometry x")?,
                    number(4, "odometry y")?,
                    number(5, "odometry theta")?,
                );
                let beams = log.lidars[robot].beams;
                if fields.len() != 6 + beams {
                    return Err(bad(format!(
                        "{} ranges, but `{name}` has {beams} beams",
                        fields.len().saturating_sub(6)
                    )));
                }
                let mut ranges = Vec::with_capacity(beams);
                for i in 0..beams {
                    if fields[6 + i] == "-" {
                        ranges.push(f32::INFINITY);
                    } else {
                        let r = number(6 + i, "range")?;
                        if r < 0.0 {
                            return Err(bad(format!("range {r} is negative")));
                        }
                        ranges.push(r as f32);
                    }
                }
                log.scans.push(LogScan {
                    robot,
                    time,
                    odometry,
                    ranges,
                });
            }
            Some(&"DETECT") => {
                let robot_of = |i: usize| -> Result<usize> {
                    let name = fields
                        .get(i)
                        .ok_or_else(|| bad("missing robot name".into()))?;
                    log.lidars
                        .iter()
                        .position(|l| l.robot == *name)
                        .ok_or_else(|| bad(format!("robot `{name}` has no LIDAR line")))
                };
                if fields.len() != 8 {
                    return Err(bad(format!(
                        "DETECT has 7 fields (robot, time, teammate, range, bearing, heading, radius), found {}",
                        fields.len() - 1
                    )));
                }
                log.detections.push(LogDetection {
                    robot: robot_of(1)?,
                    time: number(2, "time")?,
                    teammate: robot_of(3)?,
                    range: number(4, "range")?,
                    bearing: number(5, "bearing")?,
                    heading: number(6, "heading")?,
                    radius: number(7, "radius")?,
                });
            }
            Some(other) => return Err(bad(format!("unknown record `{other}`"))),
        }
    }
    if log.scans.is_empty() {
        return Err(Error::bad_input(path, "the log has no SCAN line"));
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> (Vec<LogLidar>, Vec<ScanReading>) {
        let lidar = |name: &str, mount| LogLidar {
            robot: name.into(),
            beams: 3,
            first_bearing: -1.0,
            increment: 1.0,
            max_range: 8.0,
            mount,
        };
        // r1's laser sits off its centre, which its LIDAR line carries.
        let lidars = vec![lidar("r0", [0.0; 3]), lidar("r1", [0.05, -0.02, 0.1])];
        let scans = vec![
            ScanReading {
                robot: 0,
                time: 0.0,
                odometry: pose(0.0, 0.0, 0.0),
                ranges: vec![1.25, f32::INFINITY, 7.5],
                detections: Vec::new(),
            },
            ScanReading {
                robot: 0,
                time: 0.1,
                odometry: pose(0.05, -0.01, 0.02),
                ranges: vec![1.2, 3.0, f32::INFINITY],
                detections: vec![crate::sim::Detection {
                    teammate: 1,
                    range: 2.5,
                    bearing: -0.25,
                    heading: 3.0,
                    radius: 0.18,
                }],
            },
        ];
        (lidars, scans)
    }

    #[test]
    fn written_log_reads_back() {
        let (lidars, scans) = sample();
        let mut buf = Vec::new();
        write_header(&mut buf, &lidars).unwrap();
        for s in &scans {
            write_scan(&mut buf, &names(), s).unwrap();
        }
        let log = parse(Path::new("x.log"), buf.as_slice()).unwrap();
        assert_eq!(log.lidars, lidars);
        assert_eq!(log.scans.len(), 2);
        assert_eq!(log.scans[0].ranges, scans[0].ranges);
        assert!((log.scans[1].odometry.translation.x - 0.05).abs() < 1e-9);
        let d = &log.detections[0];
        assert_eq!((log.detections.len(), d.robot, d.teammate), (1, 0, 1));
        assert_eq!(
            (d.time, d.range, d.bearing, d.heading, d.radius),
            (0.1, 2.5, -0.25, 3.0, 0.18)
        );
    }

    fn names() -> Vec<String> {
        vec!["r0".into(), "r1".into()]
    }

    #[test]
    fn millimetres_print_like_three_decimals() {
        for mm in [0u64, 7, 12, 999, 1000, 1234, 81_830, 123_456_789] {
            let mut line = Vec::new();
            push_millimetres(&mut line, mm);
            assert_eq!(
                String::from_utf8(line).unwrap(),
                format!("{:.3}", mm as f64 / 1000.0)
            );
        }
    }

    #[test]
    fn malformed_lines_are_named() {
        let (lidars, scans) = sample();
        let mut buf = Vec::new();
        write_header(&mut buf, &lidars).unwrap();
        write_scan(&mut buf, &names(), &scans[1]).unwrap();
        let good = String::from_utf8(buf).unwrap();
        let cases = [
            (format!("{good}SCAN r0 0.2 0 0 0 1 2\n"), "line 6: 2 ranges"),
            (
                format!("{good}SCAN r0 0.05 0 0 0 1 2 3\n"),
                "line 6: time 0.05 goes back",
            ),
            (
                format!("{good}SCAN r9 0.3 0 0 0 1 2 3\n"),
                "line 6: robot `r9`",
            ),
            (
                format!("{good}SCAN r0 0.3 0 nan 0 1 2 3\n"),
                "line 6: odometry y",
            ),
            (format!("{good}FOO\n"), "line 6: unknown record"),
            (
                format!("{good}DETECT r0 0.1 r7 1 0 0 0.2\n"),
                "line 6: robot `r7`",
            ),
            (
                format!("{good}DETECT r0 0.1 r1 1 0\n"),
                "line 6: DETECT has 7",
            ),
            ("hello\n".to_string(), "line 1: not an mrmap scan log"),
            (format!("{HEADER}\n"), "no SCAN line"),
        ];
        for (text, expect) in cases {
            let err = parse(Path::new("x.log"), text.as_bytes())
                .unwrap_err()
                .to_string();
            assert!(err.contains(expect) && err.starts_with("x.log"), "{err}");
        }
    }
}
