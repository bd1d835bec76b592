//! Maps out of a bag: the last `nav_msgs/msg/OccupancyGrid` on a topic, as a map_server map
//! (`mrmap merge run.mcap:/robot_1/map …`).

use super::bag::Bag;
use super::msgs::{OccupancyGridMsg, RosMessage};
use crate::error::{Error, Result};
use crate::grid::{GridGeometry, MapServerMap};
use crate::io::limits::ReadLimits;
use std::path::Path;

/// Splits `BAG:TOPIC` (the topic starting with `/`), when the part before names a bag.
pub fn split_bag_topic(spec: &Path) -> Option<(&Path, &str)> {
    let text = spec.to_str()?;
    let at = text.find(":/")?;
    let bag = Path::new(&text[..at]);
    super::bag::is_bag(bag).then_some((bag, &text[at + 1..]))
}

/// The last map published on `topic` of the bag at `path`, refused above `max_cells` cells.
pub fn last_map(
    path: &Path,
    topic: &str,
    limits: ReadLimits,
    max_cells: usize,
) -> Result<MapServerMap> {
    let bag = Bag::open(path, limits)?;
    let bad = |what: String| Error::bad_input(path, format!("topic {topic}: {what}"));
    match bag.topic(topic) {
        None => {
            let maps: Vec<&str> = bag
                .topics_of_type(OccupancyGridMsg::TYPE)
                .iter()
                .map(|t| t.name.as_str())
                .collect();
            return Err(bad(format!(
                "not in this bag (its maps: {})",
                if maps.is_empty() {
                    "none".to_string()
                } else {
                    maps.join(", ")
                }
            )));
        }
        Some(t) if t.type_name != OccupancyGridMsg::TYPE => {
            return Err(bad(format!(
                "of type {}, not {}",
                t.type_name,
                OccupancyGridMsg::TYPE
            )));
        }
        Some(_) => {}
    }
    let mut last: Option<Vec<u8>> = None;
    bag.read(&[topic], &mut |_, _, bytes| {
        last = Some(bytes.to_vec());
        Ok(())
    })?;
    let Some(bytes) = last else {
        return Err(bad("no messages".into()));
    };
    let m = OccupancyGridMsg::from_cdr(&bytes)
        .map_err(|e| bad(format!("its last message is not an OccupancyGrid: {e}")))?;
    map_of_message(m, max_cells).map_err(bad)
}

/// An OccupancyGrid message as a map_server map, or why it is not a map: more than `max_cells`
/// cells, cells that do not fill its width × height, a value outside −1 and 0–100, a resolution
/// or size that makes no grid.
pub fn map_of_message(
    m: OccupancyGridMsg,
    max_cells: usize,
) -> std::result::Result<MapServerMap, String> {
    let (w, h) = (m.width as usize, m.height as usize);
    if w.saturating_mul(h) > max_cells {
        return Err(format!(
            "{w} × {h} cells: more than the {max_cells} allowed (--max-cells)"
        ));
    }
    if m.data.len() != w * h {
        return Err(format!("{} cells for a {w} × {h} map", m.data.len()));
    }
    if let Some(v) = m.data.iter().find(|&&v| !(-1..=100).contains(&v)) {
        return Err(format!("cell value {v}: occupancy is −1 or 0 to 100"));
    }
    // The message holds a float32: read it as the decimal it was written from (0.05, not
    // 0.0500000007), which is what the map's author chose.
    let resolution: f64 = m.resolution.to_string().parse().unwrap_or(f64::NAN);
    let geometry = GridGeometry::new(resolution, m.origin.planar(), w, h).ok_or_else(|| {
        format!(
            "resolution {} and size {w} × {h} make no grid",
            m.resolution
        )
    })?;
    Ok(MapServerMap::trinary(geometry, m.data))
}
