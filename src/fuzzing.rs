//! One entry point per reader of outside input, taking raw bytes: what the fuzz targets in
//! `fuzz/` call, and what `tests/fuzz_corpus.rs` replays every corpus and regression file
//! through. Each returns whether the input was accepted; a bad input must come back as an error,
//! never a panic, a hang or a huge allocation. The limits are the commands' defaults, lowered
//! where a default would let one input take gigabytes (the fuzzer's budget is 1 GiB).

use crate::io::limits::ReadLimits;
use crate::ros2::RosMessage;
use std::path::Path;

/// The cells an image may hold here: a fuzzer's 1 GiB budget, with room to spare.
const MAX_CELLS: usize = 4_000_000;

/// Bytes an input may unpack to here.
const MAX_BYTES: u64 = 64 << 20;

fn limits() -> ReadLimits {
    ReadLimits {
        max_bytes: MAX_BYTES,
        ..ReadLimits::default()
    }
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// A map_server YAML (its metadata; the image is another target).
pub fn map_yaml(data: &[u8]) -> bool {
    text(data)
        .is_some_and(|t| crate::grid::map_server::check_yaml(Path::new("fuzz.yaml"), t).is_ok())
}

/// A map image (PGM or PNG, by content), through the size check before decoding.
pub fn map_image(data: &[u8]) -> bool {
    crate::grid::map_server::decode_gray_image_within(Path::new("fuzz.pgm"), data, MAX_CELLS)
        .is_ok()
}

/// A scenario file.
pub fn scenario_toml(data: &[u8]) -> bool {
    text(data).is_some_and(|t| {
        crate::scenario::Scenario::parse(Path::new("fuzz/scenario.toml"), t).is_ok()
    })
}

/// A CARMEN log, plain or gzip.
pub fn carmen_log(data: &[u8]) -> bool {
    let path = Path::new("fuzz.log");
    let Ok(input) = crate::io::carmen::maybe_gunzip(data, limits().max_bytes) else {
        return false;
    };
    crate::io::carmen::parse_within(path, input, limits().max_line_bytes).is_ok()
}

/// An mrmap scan log.
pub fn scan_log(data: &[u8]) -> bool {
    crate::io::scan_log::parse_within(Path::new("fuzz.log"), data, limits().max_line_bytes).is_ok()
}

/// A Stage worldfile, read and converted, as if it were `fuzz/stage/fuzz.world`: beside it,
/// `bitmaps/cave.png` exists (so a floorplan can pass), and includes are found or not.
pub fn stage_world(data: &[u8]) -> bool {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/stage/fuzz.world");
    text(data).is_some_and(|t| crate::scenario::stage_world::convert_text(&path, t).is_ok())
}

/// An MCAP bag held in memory, every record read.
pub fn rosbag_mcap(data: &[u8]) -> bool {
    crate::ros2::bag::mcap_topics(Path::new("fuzz.mcap"), data, limits()).is_ok()
}

/// One CDR message, read as each message type mrmap reads.
pub fn ros2_cdr(data: &[u8]) -> bool {
    use crate::ros2::{Clock, LaserScan, OccupancyGridMsg, Odometry, TfMessage};
    let any = [
        LaserScan::from_cdr(data).is_ok(),
        Odometry::from_cdr(data).is_ok(),
        TfMessage::from_cdr(data).is_ok(),
        OccupancyGridMsg::from_cdr(data).is_ok(),
        Clock::from_cdr(data).is_ok(),
    ];
    any.iter().any(|&ok| ok)
}

/// A reader's entry point: the input's bytes in, whether it was accepted out.
pub type Target = fn(&[u8]) -> bool;

/// The targets by name, as `fuzz/` and the corpus test know them.
pub const TARGETS: [(&str, Target); 8] = [
    ("map_yaml", map_yaml),
    ("map_image", map_image),
    ("scenario_toml", scenario_toml),
    ("carmen_log", carmen_log),
    ("scan_log", scan_log),
    ("stage_world", stage_world),
    ("rosbag_mcap", rosbag_mcap),
    ("ros2_cdr", ros2_cdr),
];
