//! ROS map_server maps: a YAML file of metadata beside a PGM or PNG image.
//!
//! Reading follows ROS map_server's `image_loader` exactly: a pixel's channels (not alpha) are
//! averaged to `v`; `negate` replaces `v` by `255 − v`; in `raw` mode the cell value is `v` itself;
//! otherwise `p = (255 − v) / 255` gives occupied (100) above `occupied_thresh`, free (0) below
//! `free_thresh`, and between them unknown (−1) in `trinary` mode or `1 + 98·ratio` in `scale` mode.
//! Writing follows map_saver (trinary: 0 → 254, 100 → 0, unknown → 205), and in `scale` mode picks
//! for each value a pixel that reads back as that value, so every round trip is exact.

use super::{CellState, GridGeometry, OccupancyGrid};
use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomically;
use std::path::{Path, PathBuf};
use yaml_rust2::{Yaml, YamlLoader};

/// The most cells a map may have unless a command is told otherwise (`--max-cells`): 25 million,
/// a 100 m square at 0.02 m (250 m at 0.05 m).
pub const DEFAULT_MAX_CELLS: usize = 25_000_000;

/// How image pixels map to cell values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied, free, or unknown.
    Trinary,
    /// Occupied, free, or a scaled value in between.
    Scale,
    /// The pixel value is the cell value.
    Raw,
}

impl MapMode {
    fn name(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// A map as ROS holds it: cell values −1 (unknown) or 0..=100 (occupancy per cent), row 0 at the
/// bottom, plus the metadata that tells how to turn pixels into values.
#[derive(Debug, Clone, PartialEq)]
pub struct MapServerMap {
    /// Resolution, origin and size.
    pub geometry: GridGeometry,
    /// One value per cell, row-major, row 0 at the bottom (the image's last row).
    pub cells: Vec<i8>,
    /// Whether white means occupied.
    pub negate: bool,
    /// Probability above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Probability below which a pixel is free.
    pub free_thresh: f64,
    /// Pixel interpretation.
    pub mode: MapMode,
    /// YAML keys that map_server does not know and that were ignored.
    pub ignored_keys: Vec<String>,
}

/// Value of an occupied cell.
pub const OCCUPIED: i8 = 100;
/// Value of a free cell.
pub const FREE: i8 = 0;
/// Value of an unknown cell.
pub const UNKNOWN: i8 = -1;

impl MapServerMap {
    /// A trinary map of the given cell values with the ROS default thresholds.
    pub fn trinary(geometry: GridGeometry, cells: Vec<i8>) -> Self {
        assert_eq!(cells.len(), geometry.len(), "one value per cell");
        Self {
            geometry,
            cells,
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: MapMode::Trinary,
            ignored_keys: Vec::new(),
        }
    }

    /// The ternary state of a cell value, with map_saver's thresholds (≥ 65 occupied, ≤ 25 free).
    pub fn state_of_value(v: i8) -> CellState {
        match v {
            0..=25 => CellState::Free,
            65..=100 => CellState::Occupied,
            _ => CellState::Unknown,
        }
    }

    /// The map as a ternary occupancy grid.
    pub fn to_occupancy(&self) -> OccupancyGrid {
        let states: Vec<CellState> = self
            .cells
            .iter()
            .map(|&v| Self::state_of_value(v))
            .collect();
        OccupancyGrid::from_states(self.geometry, &states)
    }

    /// A trinary map of an occupancy grid's ternary view.
    pub fn from_occupancy(grid: &OccupancyGrid) -> Self {
        let cells = grid
            .states()
            .into_iter()
            .map(|s| match s {
                CellState::Unknown => UNKNOWN,
                CellState::Free => FREE,
                CellState::Occupied => OCCUPIED,
            })
            .collect();
        Self::trinary(*grid.geometry(), cells)
    }

    /// Reads `yaml` and the image it names, up to [`DEFAULT_MAX_CELLS`].
    pub fn load(yaml: &Path) -> Result<Self> {
        Self::load_within(yaml, DEFAULT_MAX_CELLS)
    }

    /// [`Self::load`], refusing an image of more than `max_cells` pixels from its header, before
    /// it is decoded (a 20000 × 20000 PNG of a few megabytes decodes into gigabytes), and once
    /// more after decoding, for a header the size check could not read.
    pub fn load_within(yaml: &Path, max_cells: usize) -> Result<Self> {
        let over = |w: usize, h: usize| {
            Error::bad_input(
                yaml,
                format!("{w} × {h} cells is over the limit of {max_cells} (--max-cells)"),
            )
        };
        let text = std::fs::read_to_string(yaml)
            .map_err(|e| Error::bad_input(yaml, format!("cannot read map metadata: {e}")))?;
        let meta = parse_yaml(yaml, &text)?;
        let image_path = yaml.parent().unwrap_or(Path::new(".")).join(&meta.image);
        let bytes = std::fs::read(&image_path)
            .map_err(|e| Error::bad_input(&image_path, format!("cannot read image: {e}")))?;
        if let Some((w, h)) = header_dimensions(&bytes)
            && w.saturating_mul(h) > max_cells
        {
            return Err(over(w, h));
        }
        let pixels = decode_gray_image(&image_path, &bytes)?;
        if pixels.width.saturating_mul(pixels.height) > max_cells {
            return Err(over(pixels.width, pixels.height));
        }
        let geometry = GridGeometry::from_origin_xy_yaw(
            meta.resolution,
            meta.origin,
            pixels.width,
            pixels.height,
        )
        .ok_or_else(|| Error::bad_input(yaml, "invalid `resolution` or `origin`"))?;
        let mut cells = vec![UNKNOWN; geometry.len()];
        for row in 0..pixels.height {
            let image_row = pixels.height - 1 - row;
            for col in 0..pixels.width {
                let i = image_row * pixels.width + col;
                cells[row * pixels.width + col] = pixel_to_value(
                    pixels.value[i],
                    pixels.opaque[i],
                    meta.negate,
                    meta.occupied_thresh,
                    meta.free_thresh,
                    meta.mode,
                );
            }
        }
        Ok(Self {
            geometry,
            cells,
            negate: meta.negate,
            occupied_thresh: meta.occupied_thresh,
            free_thresh: meta.free_thresh,
            mode: meta.mode,
            ignored_keys: meta.ignored_keys,
        })
    }

    /// Writes `yaml` and, beside it, the image (PGM, or PNG when `image_name` ends in `.png`;
    /// by default `<yaml stem>.pgm`). Both files are written atomically.
    pub fn save(&self, yaml: &Path, image_name: Option<&str>) -> Result<()> {
        let stem = yaml
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "map".into());
        let image_name = image_name
            .map(str::to_owned)
            .unwrap_or(format!("{stem}.pgm"));
        let image_path = yaml.parent().unwrap_or(Path::new(".")).join(&image_name);
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let table = ScaleInverse::new(self);
        let mut pixels = vec![0u8; w * h];
        for row in 0..h {
            for col in 0..w {
                let v = self.cells[row * w + col];
                pixels[(h - 1 - row) * w + col] = table.pixel_of(v);
            }
        }
        // In scale mode only transparency makes a pixel unknown (PGM has none: unknown is lost there).
        let transparent_unknown = self.mode == MapMode::Scale && self.cells.contains(&UNKNOWN);
        let encoded = if transparent_unknown && is_png(&image_path) {
            let mut rgba = Vec::with_capacity(2 * w * h);
            for row in (0..h).rev() {
                for col in 0..w {
                    let v = self.cells[row * w + col];
                    rgba.extend_from_slice(&[
                        table.pixel_of(v),
                        if v == UNKNOWN { 0 } else { 255 },
                    ]);
                }
            }
            let mut out = Vec::new();
            image::ImageBuffer::<image::LumaA<u8>, _>::from_raw(w as u32, h as u32, rgba)
                .expect("buffer matches size")
                .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
                .map_err(|e| Error::output(&image_path, std::io::Error::other(e)))?;
            out
        } else {
            encode_gray(&image_path, &pixels, w, h)?
        };
        write_file_atomically(&image_path, &encoded)?;
        let origin = self.geometry.origin();
        let text = format!(
            "image: {image_name}\nmode: {}\nresolution: {}\norigin: [{}, {}, {}]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\n",
            self.mode.name(),
            self.geometry.resolution(),
            origin.translation.x,
            origin.translation.y,
            self.geometry.origin_yaw(),
            u8::from(self.negate),
            self.occupied_thresh,
            self.free_thresh,
        );
        write_file_atomically(yaml, text.as_bytes())
    }
}

fn pixel_to_value(
    v: u8,
    opaque: bool,
    negate: bool,
    occ_th: f64,
    free_th: f64,
    mode: MapMode,
) -> i8 {
    let v = if negate { 255 - v } else { v };
    if mode == MapMode::Raw {
        return v as i8;
    }
    let occ = (255.0 - v as f64) / 255.0;
    if occ > occ_th {
        OCCUPIED
    } else if occ < free_th {
        FREE
    } else if mode == MapMode::Trinary || !opaque {
        UNKNOWN
    } else {
        let ratio = (occ - free_th) / (occ_th - free_th);
        (1.0 + 98.0 * ratio) as i8
    }
}

/// For each cell value, the pixel that map_server reads back as that value.
struct ScaleInverse {
    pixel: [u8; 256],
}

impl ScaleInverse {
    fn new(map: &MapServerMap) -> Self {
        let mut pixel = [0u8; 256];
        match map.mode {
            MapMode::Raw => {
                for (v, p) in pixel.iter_mut().enumerate() {
                    *p = v as u8;
                }
            }
            MapMode::Trinary | MapMode::Scale => {
                // map_saver's trinary choice first, then every pixel that reads back exactly.
                let raw_of = |p: u8| if map.negate { 255 - p } else { p };
                let mut filled = [false; 256];
                for (value, p) in [(FREE, 254u8), (OCCUPIED, 0u8), (UNKNOWN, 205u8)] {
                    let p = raw_of(p);
                    let back = pixel_to_value(
                        p,
                        true,
                        map.negate,
                        map.occupied_thresh,
                        map.free_thresh,
                        map.mode,
                    );
                    if back == value {
                        pixel[value as u8 as usize] = p;
                        filled[value as u8 as usize] = true;
                    }
                }
                for p in 0..=255u8 {
                    let back = pixel_to_value(
                        p,
                        true,
                        map.negate,
                        map.occupied_thresh,
                        map.free_thresh,
                        map.mode,
                    );
                    let slot = back as u8 as usize;
                    if !filled[slot] {
                        pixel[slot] = p;
                        filled[slot] = true;
                    }
                }
                // Values no pixel can express (99 in scale mode, 50 in a trinary map) take the
                // pixel of the nearest value that one can; unknown takes map_saver's 205.
                for v in -128i16..=127 {
                    let slot = v as i8 as u8 as usize;
                    if filled[slot] {
                        continue;
                    }
                    let nearest = (0..=100i16)
                        .filter(|&u| filled[u as i8 as u8 as usize])
                        .min_by_key(|&u| (u - v).abs());
                    pixel[slot] = match (v, nearest) {
                        (0..=100, Some(u)) => pixel[u as i8 as u8 as usize],
                        _ => raw_of(205),
                    };
                }
            }
        }
        Self { pixel }
    }

    fn pixel_of(&self, v: i8) -> u8 {
        self.pixel[v as u8 as usize]
    }
}

struct Meta {
    image: PathBuf,
    resolution: f64,
    origin: [f64; 3],
    negate: bool,
    occupied_thresh: f64,
    free_thresh: f64,
    mode: MapMode,
    ignored_keys: Vec<String>,
}

fn yaml_number(v: &Yaml) -> Option<f64> {
    match v {
        Yaml::Real(s) => s.parse().ok(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Checks a map's YAML metadata as [`MapServerMap::load`] reads it (keys, numbers, thresholds),
/// without opening its image; `path` names it in errors.
pub fn check_yaml(path: &Path, text: &str) -> Result<()> {
    parse_yaml(path, text).map(|_| ())
}

fn parse_yaml(path: &Path, text: &str) -> Result<Meta> {
    let bad = |m: String| Error::bad_input(path, m);
    let docs = YamlLoader::load_from_str(text).map_err(|e| bad(format!("not valid YAML: {e}")))?;
    let doc = docs.into_iter().next().ok_or_else(|| {
        bad("empty file, expected map_server keys `image`, `resolution`, `origin`".into())
    })?;
    let hash = doc
        .as_hash()
        .ok_or_else(|| bad("expected a mapping of map_server keys".into()))?;
    let get = |key: &str| hash.get(&Yaml::String(key.into()));
    let number = |key: &str, default: Option<f64>| -> Result<f64> {
        match get(key) {
            None => default.ok_or_else(|| bad(format!("missing key `{key}`"))),
            Some(v) => match yaml_number(v) {
                Some(x) if x.is_finite() => Ok(x),
                Some(_) => Err(bad(format!("`{key}` must be a finite number"))),
                None => Err(bad(format!("`{key}` must be a number, found {v:?}"))),
            },
        }
    };
    let image = match get("image") {
        Some(Yaml::String(s)) if !s.is_empty() => PathBuf::from(s),
        Some(v) => return Err(bad(format!("`image` must be a file name, found {v:?}"))),
        None => return Err(bad("missing key `image`".into())),
    };
    let resolution = number("resolution", None)?;
    if resolution <= 0.0 {
        return Err(bad(format!(
            "`resolution` must be positive, found {resolution}"
        )));
    }
    let origin = match get("origin") {
        Some(Yaml::Array(a)) if a.len() == 3 => {
            let mut o = [0.0; 3];
            for (k, v) in a.iter().enumerate() {
                o[k] = yaml_number(v).filter(|x| x.is_finite()).ok_or_else(|| {
                    bad(format!(
                        "`origin[{k}]` must be a finite number, found {v:?}"
                    ))
                })?;
            }
            o
        }
        Some(v) => return Err(bad(format!("`origin` must be [x, y, yaw], found {v:?}"))),
        None => return Err(bad("missing key `origin`".into())),
    };
    let negate = match get("negate") {
        None => false,
        Some(Yaml::Integer(0)) | Some(Yaml::Boolean(false)) => false,
        Some(Yaml::Integer(1)) | Some(Yaml::Boolean(true)) => true,
        Some(v) => return Err(bad(format!("`negate` must be 0 or 1, found {v:?}"))),
    };
    let occupied_thresh = number("occupied_thresh", Some(0.65))?;
    let free_thresh = number("free_thresh", Some(0.196))?;
    if !(0.0..=1.0).contains(&occupied_thresh) || !(0.0..=1.0).contains(&free_thresh) {
        return Err(bad(
            "`occupied_thresh` and `free_thresh` must lie in [0, 1]".into(),
        ));
    }
    if free_thresh >= occupied_thresh {
        return Err(bad(format!(
            "`free_thresh` ({free_thresh}) must be below `occupied_thresh` ({occupied_thresh})"
        )));
    }
    let mode = match get("mode") {
        None => MapMode::Trinary,
        Some(Yaml::String(s)) => match s.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            other => {
                return Err(bad(format!(
                    "`mode` must be trinary, scale or raw, found `{other}`"
                )));
            }
        },
        Some(v) => {
            return Err(bad(format!(
                "`mode` must be trinary, scale or raw, found {v:?}"
            )));
        }
    };
    const KNOWN: [&str; 7] = [
        "image",
        "resolution",
        "origin",
        "negate",
        "occupied_thresh",
        "free_thresh",
        "mode",
    ];
    let ignored_keys = hash
        .keys()
        .filter_map(|k| k.as_str())
        .filter(|k| !KNOWN.contains(k))
        .map(str::to_owned)
        .collect();
    Ok(Meta {
        image,
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
        ignored_keys,
    })
}

/// A grey image as map_server sees it: the channel average of each pixel, and whether it is opaque.
pub struct GrayImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channel average per pixel, top row first.
    pub value: Vec<u8>,
    /// False where the alpha channel is below full.
    pub opaque: Vec<bool>,
}

/// Width and height from an image's header, without decoding it (`None` when the header does
/// not say).
fn header_dimensions(bytes: &[u8]) -> Option<(usize, usize)> {
    let (w, h) = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .ok()?
        .into_dimensions()
        .ok()?;
    Some((w as usize, h as usize))
}

/// [`read_gray_image`], refusing an image of more than `max_cells` pixels before decoding it.
pub fn read_gray_image_within(path: &Path, max_cells: usize) -> Result<GrayImage> {
    let bytes = std::fs::read(path)
        .map_err(|e| Error::bad_input(path, format!("cannot read image: {e}")))?;
    decode_gray_image_within(path, &bytes, max_cells)
}

/// [`decode_gray_image`], refusing an image of more than `max_cells` pixels from its header,
/// before decoding it.
pub fn decode_gray_image_within(path: &Path, bytes: &[u8], max_cells: usize) -> Result<GrayImage> {
    let over = |w: usize, h: usize| {
        Error::bad_input(
            path,
            format!("{w} × {h} pixels is over the limit of {max_cells}"),
        )
    };
    if let Some((w, h)) = header_dimensions(bytes)
        && w.saturating_mul(h) > max_cells
    {
        return Err(over(w, h));
    }
    let image = decode_gray_image(path, bytes)?;
    if image.width.saturating_mul(image.height) > max_cells {
        return Err(over(image.width, image.height));
    }
    Ok(image)
}

/// Reads a PGM (P2 or P5), PNG or other 8/16-bit image as map_server does.
pub fn read_gray_image(path: &Path) -> Result<GrayImage> {
    let bytes = std::fs::read(path)
        .map_err(|e| Error::bad_input(path, format!("cannot read image: {e}")))?;
    decode_gray_image(path, &bytes)
}

/// Decodes image bytes as map_server does; `path` names them in errors.
pub fn decode_gray_image(path: &Path, bytes: &[u8]) -> Result<GrayImage> {
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::bad_input(path, format!("cannot read image: {e}")))?
        .decode()
        .map_err(|e| Error::bad_input(path, format!("not a readable PGM/PNG image: {e}")))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    if width == 0 || height == 0 {
        return Err(Error::bad_input(path, "image has no pixels"));
    }
    let rgba = img.to_rgba8();
    let has_color = img.color().has_color();
    let has_alpha = img.color().has_alpha();
    let mut value = Vec::with_capacity(width * height);
    let mut opaque = Vec::with_capacity(width * height);
    for p in rgba.pixels() {
        let [r, g, b, a] = p.0;
        value.push(if has_color {
            ((r as u32 + g as u32 + b as u32) / 3) as u8
        } else {
            r
        });
        opaque.push(!has_alpha || a == 255);
    }
    Ok(GrayImage {
        width,
        height,
        value,
        opaque,
    })
}

fn is_png(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// Encodes grey pixels (top row first) as PNG or binary PGM, by the path's extension.
pub fn encode_gray(path: &Path, pixels: &[u8], width: usize, height: usize) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    if is_png(path) {
        let img = image::GrayImage::from_raw(width as u32, height as u32, pixels.to_vec())
            .expect("pixel buffer matches size");
        img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
            .map_err(|e| Error::output(path, std::io::Error::other(e)))?;
    } else {
        out.extend_from_slice(format!("P5\n# CREATOR: mrmap\n{width} {height}\n255\n").as_bytes());
        out.extend_from_slice(pixels);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(dir: &Path, yaml_extra: &str, pgm: &[u8]) -> PathBuf {
        std::fs::write(dir.join("m.pgm"), pgm).unwrap();
        let yaml = dir.join("m.yaml");
        std::fs::write(
            &yaml,
            format!("image: m.pgm\nresolution: 0.5\norigin: [1.0, -2.0, 0.25]\n{yaml_extra}"),
        )
        .unwrap();
        yaml
    }

    #[test]
    fn reads_like_ros_with_bottom_row_first() {
        let dir = tempfile::tempdir().unwrap();
        // 3×2 ASCII PGM: top row 0 254 205, bottom row 255 100 60.
        let yaml = tiny(dir.path(), "", b"P2\n3 2\n255\n0 254 205\n255 100 60\n");
        let m = MapServerMap::load(&yaml).unwrap();
        assert_eq!(m.geometry.width(), 3);
        assert_eq!(
            m.cells,
            vec![FREE, UNKNOWN, OCCUPIED, OCCUPIED, FREE, UNKNOWN]
        );
        assert_eq!(m.geometry.resolution(), 0.5);
        assert!((m.geometry.origin().rotation.angle() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn negate_flips_and_scale_interpolates() {
        let dir = tempfile::tempdir().unwrap();
        let yaml = tiny(
            dir.path(),
            "negate: 1\nmode: scale\n",
            b"P2\n3 1\n255\n0 255 128\n",
        );
        let m = MapServerMap::load(&yaml).unwrap();
        assert_eq!(m.cells[0], FREE);
        assert_eq!(m.cells[1], OCCUPIED);
        // negated 128 → 127 → p = 0.502, ratio (0.502 − 0.196) / (0.65 − 0.196) = 0.674 → 1 + 98·0.674 = 67
        assert_eq!(m.cells[2], 67);
    }

    #[test]
    fn round_trip_is_exact_in_every_mode() {
        let dir = tempfile::tempdir().unwrap();
        for (mode, negate) in [
            (MapMode::Trinary, false),
            (MapMode::Trinary, true),
            (MapMode::Scale, false),
            (MapMode::Scale, true),
            (MapMode::Raw, false),
        ] {
            let g = GridGeometry::from_origin_xy_yaw(0.05, [-3.5, 1.25, 0.1], 7, 5).unwrap();
            for ext in ["pgm", "png"] {
                // Every value the mode can express: scale mode reaches 99 by no pixel, and its
                // unknown needs the transparency that only PNG has.
                let values: Vec<i8> = match mode {
                    MapMode::Trinary => [-1, 0, 100].repeat(12)[..35].to_vec(),
                    MapMode::Scale => (0..35)
                        .map(|i| match i {
                            33 => 100,
                            34 if ext == "png" => -1,
                            34 => 98,
                            _ => (i * 3) as i8,
                        })
                        .collect(),
                    MapMode::Raw => (0..35).map(|i| (i * 7 - 1) as i8).collect(),
                };
                let mut m = MapServerMap::trinary(g, values);
                m.mode = mode;
                m.negate = negate;
                let yaml = dir.path().join(format!("rt_{ext}.yaml"));
                m.save(&yaml, Some(&format!("rt_{ext}.{ext}"))).unwrap();
                let back = MapServerMap::load(&yaml).unwrap();
                assert_eq!(back, m, "mode {mode:?} negate {negate} {ext}");
            }
        }
    }

    /// An image's size is read from its header and refused before anything is decoded: these
    /// headers promise 20000 × 20000 pixels and hold none, so only the header can have spoken.
    #[test]
    fn an_image_over_the_limit_is_refused_from_its_header() {
        let dir = tempfile::tempdir().unwrap();
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut ihdr = b"IHDR".to_vec();
        ihdr.extend_from_slice(&20000u32.to_be_bytes());
        ihdr.extend_from_slice(&20000u32.to_be_bytes());
        ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
        let mut crc = flate2::Crc::new();
        crc.update(&ihdr);
        png.extend_from_slice(&13u32.to_be_bytes());
        png.extend_from_slice(&ihdr);
        png.extend_from_slice(&crc.sum().to_be_bytes());
        // An empty data chunk: where a reader stops reading the header.
        let mut crc = flate2::Crc::new();
        crc.update(b"IDAT");
        png.extend_from_slice(&0u32.to_be_bytes());
        png.extend_from_slice(b"IDAT");
        png.extend_from_slice(&crc.sum().to_be_bytes());
        for (name, bytes) in [
            ("big.png", png),
            ("big.pgm", b"P5\n20000 20000\n255\n".to_vec()),
        ] {
            std::fs::write(dir.path().join(name), bytes).unwrap();
            let yaml = dir.path().join(format!("{name}.yaml"));
            std::fs::write(
                &yaml,
                format!("image: {name}\nresolution: 0.05\norigin: [0, 0, 0]\n"),
            )
            .unwrap();
            let err = MapServerMap::load_within(&yaml, 4_000_000)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("20000 × 20000") && err.contains("--max-cells") && err.contains(name),
                "{err}"
            );
            // Without a limit the header passes, and decoding finds no pixels.
            let err = MapServerMap::load_within(&yaml, usize::MAX)
                .unwrap_err()
                .to_string();
            assert!(err.contains("not a readable"), "{err}");
        }
    }

    #[test]
    fn bad_metadata_names_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let pgm = b"P2\n1 1\n255\n0\n";
        for (extra, expect) in [
            ("negate: 3\n", "negate"),
            ("mode: fancy\n", "mode"),
            ("free_thresh: 0.9\n", "free_thresh"),
        ] {
            let yaml = tiny(dir.path(), extra, pgm);
            let err = MapServerMap::load(&yaml).unwrap_err().to_string();
            assert!(err.contains(expect) && err.contains("m.yaml"), "{err}");
        }
        std::fs::write(
            dir.path().join("n.yaml"),
            "image: m.pgm\nresolution: 0.1\norigin: [.nan, 0, 0]\n",
        )
        .unwrap();
        let err = MapServerMap::load(&dir.path().join("n.yaml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("origin[0]"), "{err}");
        std::fs::write(
            dir.path().join("r.yaml"),
            "image: m.pgm\norigin: [0, 0, 0]\n",
        )
        .unwrap();
        let err = MapServerMap::load(&dir.path().join("r.yaml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing key `resolution`"), "{err}");
        std::fs::write(dir.path().join("junk.pgm"), b"hello, not an image").unwrap();
        std::fs::write(
            dir.path().join("j.yaml"),
            "image: junk.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
        )
        .unwrap();
        let err = MapServerMap::load(&dir.path().join("j.yaml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("junk.pgm") && err.contains("image"), "{err}");
    }
}
