//! Reading rosbag2 bags: a bag's folder (its `metadata.yaml` naming the storage and its files, as
//! `ros2 bag record` writes it), or one `.mcap` or `.db3` file. MCAP is read as a stream of
//! records with the `mcap` crate; chunks compressed with zstd or lz4 are unpacked here (pure
//! Rust, so the build needs no C library). SQLite3 bags are read with `rusqlite`.
//!
//! What a bag may cost is bounded before it is paid: the files' size, and each chunk's unpacked
//! size, against [`ReadLimits::max_bytes`].

use crate::error::{Error, Result};
use crate::io::limits::ReadLimits;
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// A topic of the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    /// Its name (`/scan`).
    pub name: String,
    /// Its type (`sensor_msgs/msg/LaserScan`).
    pub type_name: String,
    /// Messages on it.
    pub count: u64,
}

/// What is called for each message read: its topic, log time (ns) and CDR bytes.
pub type Visit<'a> = dyn FnMut(&str, u64, &[u8]) -> Result<()> + 'a;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Storage {
    Mcap,
    Sqlite,
}

/// An opened bag: where its files are and what topics it holds.
#[derive(Debug, Clone)]
pub struct Bag {
    path: PathBuf,
    storage: Storage,
    files: Vec<PathBuf>,
    topics: Vec<Topic>,
    limits: ReadLimits,
}

/// Whether `path` looks like a bag (a folder with `metadata.yaml`, or a `.mcap` / `.db3` file),
/// to tell it from a log without reading it.
pub fn is_bag(path: &Path) -> bool {
    if path.is_dir() {
        return path.join("metadata.yaml").is_file();
    }
    matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("mcap" | "db3")
    )
}

impl Bag {
    /// Opens the bag at `path` and lists its topics (reading every record once, so that a
    /// truncated or corrupt bag is refused here, before any output).
    pub fn open(path: &Path, limits: ReadLimits) -> Result<Self> {
        let (storage, files) = if path.is_dir() {
            storage_of_folder(path)?
        } else {
            let storage = match path.extension().and_then(|e| e.to_str()) {
                Some("mcap") => Storage::Mcap,
                Some("db3") => Storage::Sqlite,
                _ => {
                    return Err(Error::bad_input(
                        path,
                        "not a bag: a rosbag2 folder (with metadata.yaml), a .mcap or a .db3 file",
                    ));
                }
            };
            if !path.is_file() {
                return Err(Error::bad_input(path, "cannot read: no such file"));
            }
            (storage, vec![path.to_path_buf()])
        };
        let mut bag = Self {
            path: path.to_path_buf(),
            storage,
            files,
            topics: Vec::new(),
            limits,
        };
        let mut topics: Vec<Topic> = Vec::new();
        bag.each_message(&[], &mut |_, _, _| Ok(()), Some(&mut topics))?;
        bag.topics = topics;
        Ok(bag)
    }

    /// The bag's path as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its topics, in the order the bag first declares them.
    pub fn topics(&self) -> &[Topic] {
        &self.topics
    }

    /// The topic called `name`.
    pub fn topic(&self, name: &str) -> Option<&Topic> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The topics of type `type_name`.
    pub fn topics_of_type(&self, type_name: &str) -> Vec<&Topic> {
        self.topics
            .iter()
            .filter(|t| t.type_name == type_name)
            .collect()
    }

    /// Calls `visit(topic, log_time_ns, cdr_bytes)` for each message on one of `topics`, in the
    /// order of the bag's files and, within each, of storage (which `ros2 bag record` writes in
    /// receive order).
    pub fn read(&self, topics: &[&str], visit: &mut Visit<'_>) -> Result<()> {
        self.each_message(topics, visit, None)
    }

    fn each_message(
        &self,
        topics: &[&str],
        visit: &mut Visit<'_>,
        mut listing: Option<&mut Vec<Topic>>,
    ) -> Result<()> {
        for file in &self.files {
            let size = std::fs::metadata(file)
                .map_err(|e| Error::bad_input(file, format!("cannot read: {e}")))?
                .len();
            if size > self.limits.max_bytes {
                return Err(Error::bad_input(
                    file,
                    format!(
                        "{size} bytes: more than the {} bytes a bag may hold (--max-log-bytes)",
                        self.limits.max_bytes
                    ),
                ));
            }
            match self.storage {
                Storage::Mcap => {
                    read_mcap(file, self.limits, topics, visit, listing.as_deref_mut())?
                }
                Storage::Sqlite => read_sqlite(file, topics, visit, listing.as_deref_mut())?,
            }
        }
        Ok(())
    }
}

fn storage_of_folder(dir: &Path) -> Result<(Storage, Vec<PathBuf>)> {
    let yaml_path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&yaml_path).map_err(|e| {
        Error::bad_input(
            &yaml_path,
            format!("cannot read ({e}): a bag's folder holds the metadata.yaml that `ros2 bag record` writes"),
        )
    })?;
    let docs = yaml_rust2::YamlLoader::load_from_str(&text)
        .map_err(|e| Error::bad_input(&yaml_path, format!("not YAML: {e}")))?;
    let info = docs
        .first()
        .map(|d| &d["rosbag2_bagfile_information"])
        .filter(|i| !i.is_badvalue())
        .ok_or_else(|| Error::bad_input(&yaml_path, "no `rosbag2_bagfile_information`"))?;
    let storage = match info["storage_identifier"].as_str() {
        Some("mcap") => Storage::Mcap,
        Some("sqlite3") => Storage::Sqlite,
        Some(other) => {
            return Err(Error::bad_input(
                &yaml_path,
                format!("storage `{other}`: mrmap reads mcap and sqlite3 bags"),
            ));
        }
        None => return Err(Error::bad_input(&yaml_path, "no `storage_identifier`")),
    };
    if let Some(mode) = info["compression_mode"].as_str()
        && !mode.is_empty()
        && !mode.eq_ignore_ascii_case("none")
    {
        return Err(Error::bad_input(
            &yaml_path,
            format!(
                "compression_mode `{mode}`: whole-file and per-message compression are not read; \
                 decompress it first (`ros2 bag convert`)"
            ),
        ));
    }
    let files: Vec<PathBuf> = info["relative_file_paths"]
        .as_vec()
        .map(|v| {
            v.iter()
                .filter_map(|f| f.as_str())
                .map(|f| dir.join(f))
                .collect()
        })
        .unwrap_or_default();
    if files.is_empty() {
        return Err(Error::bad_input(&yaml_path, "no `relative_file_paths`"));
    }
    for f in &files {
        if !f.is_file() {
            return Err(Error::bad_input(
                &yaml_path,
                format!("names {}, which is missing", f.display()),
            ));
        }
    }
    Ok((storage, files))
}

fn note_topic(listing: &mut Option<&mut Vec<Topic>>, name: &str, type_name: &str) {
    if let Some(list) = listing
        && !list.iter().any(|t| t.name == name)
    {
        list.push(Topic {
            name: name.into(),
            type_name: type_name.into(),
            count: 0,
        });
    }
}

fn count_message(listing: &mut Option<&mut Vec<Topic>>, name: &str) {
    if let Some(list) = listing
        && let Some(t) = list.iter_mut().find(|t| t.name == name)
    {
        t.count += 1;
    }
}

/// What an MCAP stream has declared so far.
#[derive(Default)]
struct McapChannels {
    schemas: HashMap<u16, String>,
    /// Channel id → (topic, type).
    channels: HashMap<u16, (String, String)>,
}

fn read_mcap(
    path: &Path,
    limits: ReadLimits,
    topics: &[&str],
    visit: &mut Visit<'_>,
    listing: Option<&mut Vec<Topic>>,
) -> Result<()> {
    let bad = |what: String| Error::bad_input(path, what);
    let mut file = std::fs::File::open(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let size = file
        .metadata()
        .map_err(|e| bad(format!("cannot read: {e}")))?
        .len();
    read_mcap_from(path, &mut file, size, limits, topics, visit, listing)
}

/// The topics of an MCAP file held in memory, every record read as [`Bag::open`] reads them;
/// `path` names it in errors.
pub fn mcap_topics(path: &Path, bytes: &[u8], limits: ReadLimits) -> Result<Vec<Topic>> {
    let mut topics = Vec::new();
    read_mcap_from(
        path,
        &mut std::io::Cursor::new(bytes),
        bytes.len() as u64,
        limits,
        &[],
        &mut |_, _, _| Ok(()),
        Some(&mut topics),
    )?;
    Ok(topics)
}

fn read_mcap_from(
    path: &Path,
    source: &mut dyn Read,
    size: u64,
    limits: ReadLimits,
    topics: &[&str],
    visit: &mut Visit<'_>,
    mut listing: Option<&mut Vec<Topic>>,
) -> Result<()> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let bad = |what: String| Error::bad_input(path, what);
    // No record is longer than the file: a corrupt length is refused at once, not read for.
    let record_limit = usize::try_from(size.min(limits.max_bytes)).unwrap_or(usize::MAX);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(record_limit),
    );
    let mut declared = McapChannels::default();
    let mut unpacked = Vec::new();
    loop {
        let want = match reader.next_event() {
            None => break,
            Some(Err(e)) => return Err(bad(format!("not a readable MCAP file: {e}"))),
            Some(Ok(LinearReadEvent::ReadRequest(n))) => n,
            Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                let record = parse_needed(opcode, data)
                    .map_err(|e| bad(format!("a corrupt MCAP record: {e}")))?;
                match record {
                    Some(mcap::records::Record::Chunk { header, data }) => {
                        unpack_chunk(path, limits, &header, &data, &mut unpacked)?;
                        for_each_inner_record(path, &unpacked, &mut |op, body| {
                            let inner = parse_needed(op, body)
                                .map_err(|e| bad(format!("a corrupt record in a chunk: {e}")))?;
                            match inner {
                                Some(r) => on_mcap_record(
                                    path,
                                    r,
                                    &mut declared,
                                    topics,
                                    visit,
                                    &mut listing,
                                ),
                                None => Ok(()),
                            }
                        })?;
                    }
                    Some(r) => on_mcap_record(path, r, &mut declared, topics, visit, &mut listing)?,
                    None => {}
                }
                continue;
            }
        };
        // Read in bounded pieces: the reader asks for a whole record at once, and a length field
        // is only as true as the file.
        let buf = reader.insert(want.min(1 << 20));
        let n = source
            .read(buf)
            .map_err(|e| bad(format!("cannot read: {e}")))?;
        reader.notify_read(n);
    }
    Ok(())
}

/// The records a reader needs (schemas, channels, messages, chunks), parsed once every length
/// inside them is known to fit in the record: the `mcap` crate reserves what a string's length
/// says before reading it, so a 4 GiB length in a 26-byte header (found by fuzzing) would cost
/// 4 GiB. Other records are not parsed.
fn parse_needed(opcode: u8, body: &[u8]) -> Result<Option<mcap::records::Record<'_>>, String> {
    use mcap::records::op;
    // (fixed bytes before each length-prefixed field, is the field a string map) in order.
    let layout: &[(usize, bool)] = match opcode {
        op::SCHEMA => &[(2, false), (0, false), (0, false)],
        op::CHANNEL => &[(4, false), (0, false), (0, true)],
        op::CHUNK => &[(28, false)],
        op::MESSAGE => &[],
        _ => return Ok(None),
    };
    let mut at = 0usize;
    let length = |at: usize| -> Option<usize> {
        let b = body.get(at..at + 4)?;
        Some(u32::from_le_bytes(b.try_into().ok()?) as usize)
    };
    for &(fixed, is_map) in layout {
        at += fixed;
        let n = length(at).ok_or("a record ends inside a length")?;
        at += 4;
        let end = at.checked_add(n).filter(|&e| e <= body.len());
        let end = end.ok_or(format!("a length of {n} bytes runs past its record"))?;
        if is_map {
            // Key and value strings, each length-prefixed, inside the map's bytes.
            let mut k = at;
            while k < end {
                let n = length(k).ok_or("a map ends inside a length")?;
                k = (k + 4)
                    .checked_add(n)
                    .filter(|&e| e <= end)
                    .ok_or(format!("a map entry of {n} bytes runs past its map"))?;
            }
        }
        at = end;
    }
    mcap::parse_record(opcode, body)
        .map(Some)
        .map_err(|e| e.to_string())
}

fn unpack_chunk(
    path: &Path,
    limits: ReadLimits,
    header: &mcap::records::ChunkHeader,
    data: &[u8],
    out: &mut Vec<u8>,
) -> Result<()> {
    let bad = |what: String| Error::bad_input(path, what);
    if header.uncompressed_size > limits.max_bytes {
        return Err(bad(format!(
            "a chunk unpacks to {} bytes, more than the {} allowed (--max-log-bytes)",
            header.uncompressed_size, limits.max_bytes
        )));
    }
    let size = header.uncompressed_size as usize;
    out.clear();
    match header.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            out.reserve_exact(size);
            ruzstd::decoding::FrameDecoder::new()
                .decode_all_to_vec(data, out)
                .map_err(|e| bad(format!("a zstd chunk does not unpack: {e}")))?;
        }
        "lz4" => {
            let mut decoder = lz4_flex::frame::FrameDecoder::new(data);
            out.reserve_exact(size);
            decoder
                .by_ref()
                .take(header.uncompressed_size + 1)
                .read_to_end(out)
                .map_err(|e| bad(format!("an lz4 chunk does not unpack: {e}")))?;
        }
        other => {
            return Err(bad(format!(
                "chunks compressed with `{other}`: mrmap reads zstd, lz4 and uncompressed chunks"
            )));
        }
    }
    if out.len() != size {
        return Err(bad(format!(
            "a chunk unpacked to {} bytes, but its header says {size}",
            out.len()
        )));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(out) != header.uncompressed_crc {
        return Err(bad("a chunk's CRC does not match its contents".into()));
    }
    Ok(())
}

/// The records packed in a chunk: opcode, 8-byte little-endian length, body; one after another.
fn for_each_inner_record(
    path: &Path,
    bytes: &[u8],
    on: &mut dyn FnMut(u8, &[u8]) -> Result<()>,
) -> Result<()> {
    let mut at = 0;
    while at < bytes.len() {
        let Some(prefix) = bytes.get(at..at + 9) else {
            return Err(Error::bad_input(
                path,
                "a chunk ends inside a record's header",
            ));
        };
        let len = u64::from_le_bytes(prefix[1..9].try_into().expect("8 bytes"));
        let body_start = at + 9;
        let body_end = usize::try_from(len)
            .ok()
            .and_then(|l| body_start.checked_add(l))
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| Error::bad_input(path, "a chunk ends inside a record"))?;
        on(prefix[0], &bytes[body_start..body_end])?;
        at = body_end;
    }
    Ok(())
}

fn on_mcap_record(
    path: &Path,
    record: mcap::records::Record<'_>,
    declared: &mut McapChannels,
    topics: &[&str],
    visit: &mut Visit<'_>,
    listing: &mut Option<&mut Vec<Topic>>,
) -> Result<()> {
    use mcap::records::Record;
    match record {
        Record::Schema { header, .. } => {
            declared.schemas.insert(header.id, header.name);
        }
        Record::Channel(c) => {
            let type_name = declared
                .schemas
                .get(&c.schema_id)
                .cloned()
                .unwrap_or_default();
            if c.message_encoding != "cdr" && topics.contains(&c.topic.as_str()) {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "topic {}: messages encoded as `{}`, not ROS 2's cdr",
                        c.topic, c.message_encoding
                    ),
                ));
            }
            note_topic(listing, &c.topic, &type_name);
            declared.channels.insert(c.id, (c.topic, type_name));
        }
        Record::Message { header, data } => {
            let Some((topic, _)) = declared.channels.get(&header.channel_id) else {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "a message on channel {} before that channel is declared",
                        header.channel_id
                    ),
                ));
            };
            count_message(listing, topic);
            if topics.contains(&topic.as_str()) {
                visit(topic, header.log_time, &data)?;
            }
        }
        _ => {}
    }
    Ok(())
}

fn read_sqlite(
    path: &Path,
    topics: &[&str],
    visit: &mut Visit<'_>,
    mut listing: Option<&mut Vec<Topic>>,
) -> Result<()> {
    use rusqlite::{Connection, OpenFlags};
    let bad = |e: rusqlite::Error| {
        Error::bad_input(path, format!("not a readable rosbag2 SQLite3 file: {e}"))
    };
    let db = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(bad)?;
    let mut by_id: HashMap<i64, String> = HashMap::new();
    {
        let mut stmt = db
            .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
            .map_err(bad)?;
        let mut rows = stmt.query([]).map_err(bad)?;
        while let Some(row) = rows.next().map_err(bad)? {
            let id: i64 = row.get(0).map_err(bad)?;
            let name: String = row.get(1).map_err(bad)?;
            let type_name: String = row.get(2).map_err(bad)?;
            let format: String = row.get(3).map_err(bad)?;
            if format != "cdr" && topics.contains(&name.as_str()) {
                return Err(Error::bad_input(
                    path,
                    format!("topic {name}: messages serialised as `{format}`, not cdr"),
                ));
            }
            note_topic(&mut listing, &name, &type_name);
            by_id.insert(id, name);
        }
    }
    let mut stmt = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(bad)?;
    let mut rows = stmt.query([]).map_err(bad)?;
    while let Some(row) = rows.next().map_err(bad)? {
        let topic_id: i64 = row.get(0).map_err(bad)?;
        let Some(topic) = by_id.get(&topic_id) else {
            return Err(Error::bad_input(
                path,
                format!("a message of topic id {topic_id}, which the topics table does not hold"),
            ));
        };
        count_message(&mut listing, topic);
        if topics.contains(&topic.as_str()) {
            let stamp: i64 = row.get(1).map_err(bad)?;
            let data = row.get_ref(2).map_err(bad)?.as_blob().map_err(|e| {
                Error::bad_input(
                    path,
                    format!("topic {topic}: a message that is not a blob: {e}"),
                )
            })?;
            visit(topic, u64::try_from(stamp).unwrap_or(0), data)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use crate::ros2::bag_writer::{BagWriter, Qos};
    use crate::ros2::msgs::{Header, LaserScan, Odometry, Pose3, RosMessage};

    fn scan(k: usize) -> LaserScan {
        LaserScan {
            header: Header::at(k as u64 * 100_000_000, "laser"),
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: 0.5,
            range_max: 10.0,
            ranges: (0..5).map(|i| (k + i) as f32 * 0.25).collect(),
            ..LaserScan::default()
        }
    }

    fn write_bag(path: &Path, scans: usize) {
        let mut w = BagWriter::create(path).unwrap();
        for k in 0..scans {
            let ns = k as u64 * 100_000_000;
            w.write("/scan", Qos::Sensor, ns, &scan(k)).unwrap();
            let odom = Odometry {
                header: Header::at(ns, "odom"),
                child_frame_id: "base_link".into(),
                pose: Pose3::from_planar(&pose(0.1 * k as f64, 0.0, 0.0)),
                ..Odometry::default()
            };
            w.write("/odom", Qos::Reliable, ns, &odom).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn a_bag_written_reads_back_message_for_message() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_bag(&path, 30);
        let bag = Bag::open(&path, ReadLimits::default()).unwrap();
        let names: Vec<(&str, &str, u64)> = bag
            .topics()
            .iter()
            .map(|t| (t.name.as_str(), t.type_name.as_str(), t.count))
            .collect();
        assert_eq!(
            names,
            [
                ("/scan", "sensor_msgs/msg/LaserScan", 30),
                ("/odom", "nav_msgs/msg/Odometry", 30)
            ]
        );
        let mut k = 0;
        bag.read(&["/scan"], &mut |topic, ns, bytes| {
            assert_eq!(topic, "/scan");
            assert_eq!(ns, k as u64 * 100_000_000);
            assert_eq!(LaserScan::from_cdr(bytes).unwrap(), scan(k));
            k += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(k, 30);
    }

    #[test]
    fn a_cut_bag_is_refused_by_name_at_every_length() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_bag(&path, 4);
        let bytes = std::fs::read(&path).unwrap();
        let cut_path = dir.path().join("cut.mcap");
        for cut in (0..bytes.len()).step_by(7) {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let err = Bag::open(&cut_path, ReadLimits::default()).unwrap_err();
            assert!(
                err.is_bad_input() && err.to_string().contains("cut.mcap"),
                "{err}"
            );
        }
    }

    #[test]
    fn a_corrupt_byte_anywhere_is_an_error_or_a_bag_never_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_bag(&path, 3);
        let bytes = std::fs::read(&path).unwrap();
        let bent = dir.path().join("bent.mcap");
        for at in 0..bytes.len() {
            // Every byte, bent one way; every seventh also to 0xff (a length or count maxed out).
            let values = if at % 7 == 0 {
                vec![bytes[at] ^ 0x55, 0xff]
            } else {
                vec![bytes[at] ^ 0x55]
            };
            for value in values {
                let mut b = bytes.clone();
                b[at] = value;
                std::fs::write(&bent, &b).unwrap();
                if let Ok(bag) = Bag::open(&bent, ReadLimits::default()) {
                    let names: Vec<String> = bag.topics().iter().map(|t| t.name.clone()).collect();
                    let topics: Vec<&str> = names.iter().map(String::as_str).collect();
                    let _ = bag.read(&topics, &mut |_, _, bytes| {
                        let _ = LaserScan::from_cdr(bytes);
                        let _ = Odometry::from_cdr(bytes);
                        Ok(())
                    });
                }
            }
        }
    }

    #[test]
    fn a_length_past_its_record_is_refused_before_the_crate_reserves_it() {
        use mcap::records::op;
        // A channel: id, schema id, then the topic's length: 4 GiB in a record of 16 bytes.
        let mut channel = vec![1, 0, 0, 0];
        channel.extend_from_slice(&u32::MAX.to_le_bytes());
        channel.extend_from_slice(b"/scanxxx");
        let err = parse_needed(op::CHANNEL, &channel).unwrap_err();
        assert!(
            err.contains("4294967295 bytes runs past its record"),
            "{err}"
        );
        // A map entry's length inside a map that fits.
        let mut channel = vec![1, 0, 0, 0];
        for s in ["/scan", "cdr"] {
            channel.extend_from_slice(&(s.len() as u32).to_le_bytes());
            channel.extend_from_slice(s.as_bytes());
        }
        channel.extend_from_slice(&8u32.to_le_bytes());
        channel.extend_from_slice(&u32::MAX.to_le_bytes());
        channel.extend_from_slice(b"abcd");
        let err = parse_needed(op::CHANNEL, &channel).unwrap_err();
        assert!(err.contains("runs past its map"), "{err}");
        // Records a reader does not need are not parsed at all (the header the fuzzer bent).
        let mut header = Vec::new();
        header.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_needed(op::HEADER, &header).unwrap().is_none());
    }

    #[test]
    fn a_bag_larger_than_the_limit_is_refused_before_it_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_bag(&path, 50);
        let limits = ReadLimits {
            max_bytes: 4000,
            ..ReadLimits::default()
        };
        let err = Bag::open(&path, limits).unwrap_err();
        assert!(err.to_string().contains("4000"), "{err}");
    }

    #[test]
    fn a_sqlite_bag_reads_in_stamp_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.db3");
        let db = rusqlite::Connection::open(&path).unwrap();
        db.execute_batch(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                 serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                 timestamp INTEGER NOT NULL, data BLOB NOT NULL);
             INSERT INTO topics VALUES (1, '/scan', 'sensor_msgs/msg/LaserScan', 'cdr', '');",
        )
        .unwrap();
        for k in [2usize, 0, 1] {
            db.execute(
                "INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?1, ?2)",
                rusqlite::params![k as i64 * 100_000_000, scan(k).to_cdr()],
            )
            .unwrap();
        }
        drop(db);
        let bag = Bag::open(&path, ReadLimits::default()).unwrap();
        assert_eq!(bag.topics()[0].count, 3);
        let mut seen = Vec::new();
        bag.read(&["/scan"], &mut |_, ns, bytes| {
            seen.push((ns, LaserScan::from_cdr(bytes).unwrap().ranges[0]));
            Ok(())
        })
        .unwrap();
        assert_eq!(seen, [(0, 0.0), (100_000_000, 0.25), (200_000_000, 0.5)]);
        std::fs::write(&path, b"SQLite format 3\0 but not really").unwrap();
        let err = Bag::open(&path, ReadLimits::default()).unwrap_err();
        assert!(err.to_string().contains("b.db3"), "{err}");
    }
}
