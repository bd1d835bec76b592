//! What a text input may cost before it is refused: its bytes once decompressed, and each line's.
//!
//! Logs are read as streams, a line at a time, so memory follows what is kept, not the file's
//! size; but a line with no newline would be read whole, and a gzip file of a few megabytes can
//! expand to terabytes. Both are bounded here, before they are paid for.

use std::io::{BufRead, Read};

/// Bounds on a text input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Bytes the input may hold, after decompression. Default 4 GiB (the shared logs are 1.5 to
    /// 95 MB unpacked).
    pub max_bytes: u64,
    /// Bytes a line may hold. Default 1 MiB (a CARMEN `ROBOTLASER1` line of 1081 beams is about
    /// 10 kB).
    pub max_line_bytes: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_bytes: 4 << 30,
            max_line_bytes: 1 << 20,
        }
    }
}

/// A reader that fails once more than `max` bytes have come through it.
pub struct Capped<R> {
    inner: R,
    left: u64,
    max: u64,
}

impl<R: Read> Capped<R> {
    /// `inner`, refused past `max` bytes.
    pub fn new(inner: R, max: u64) -> Self {
        Self {
            inner,
            left: max,
            max,
        }
    }
}

impl<R: Read> Read for Capped<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        // One byte more than allowed is read, so that an input of exactly `max` bytes passes.
        let want = buf.len().min(self.left.saturating_add(1) as usize);
        let n = self.inner.read(&mut buf[..want])?;
        if n as u64 > self.left {
            return Err(std::io::Error::other(format!(
                "the input holds more than {} bytes (the limit; it may be a compressed file that \
                 expands without end)",
                self.max
            )));
        }
        self.left -= n as u64;
        Ok(n)
    }
}

/// Why a line could not be read.
#[derive(Debug)]
pub enum LineError {
    /// The line is longer than the limit.
    TooLong(usize),
    /// Reading failed (or the input passed its byte limit).
    Io(std::io::Error),
    /// The line is not UTF-8.
    NotText,
}

impl std::fmt::Display for LineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooLong(max) => write!(f, "longer than the limit of {max} bytes"),
            Self::Io(e) => write!(f, "cannot read: {e}"),
            Self::NotText => write!(f, "not text (invalid UTF-8)"),
        }
    }
}

/// The lines of `input` (without their `\n` or `\r\n`), each at most `max_line_bytes` long: a
/// longer one is an error as soon as its bytes pass the limit, before the rest is read.
pub fn lines_within<R: BufRead>(
    mut input: R,
    max_line_bytes: usize,
) -> impl Iterator<Item = Result<String, LineError>> {
    let mut buf = Vec::new();
    let mut failed = false;
    std::iter::from_fn(move || {
        if failed {
            return None;
        }
        buf.clear();
        // Room for the newline and a carriage return beyond the limit, and one byte to tell.
        let mut limited = (&mut input).take(max_line_bytes as u64 + 3);
        match limited.read_until(b'\n', &mut buf) {
            Ok(0) => None,
            Ok(_) => {
                let body = buf.strip_suffix(b"\n").unwrap_or(&buf);
                let body = body.strip_suffix(b"\r").unwrap_or(body);
                if body.len() > max_line_bytes {
                    failed = true;
                    return Some(Err(LineError::TooLong(max_line_bytes)));
                }
                match std::str::from_utf8(body) {
                    Ok(text) => Some(Ok(text.to_string())),
                    Err(_) => {
                        failed = true;
                        Some(Err(LineError::NotText))
                    }
                }
            }
            Err(e) => {
                failed = true;
                Some(Err(LineError::Io(e)))
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn lines_come_whole_up_to_the_limit_and_a_longer_one_stops_the_reading() {
        let text = "a b\r\nccc\n\nlast";
        let lines: Vec<String> = lines_within(text.as_bytes(), 4)
            .map(|l| l.unwrap())
            .collect();
        assert_eq!(lines, ["a b", "ccc", "", "last"]);
        let mut it = lines_within("ok\nfour\nnever\n".as_bytes(), 3);
        assert_eq!(it.next().unwrap().unwrap(), "ok");
        let err = it.next().unwrap().unwrap_err();
        assert!(err.to_string().contains("limit of 3 bytes"), "{err}");
        assert!(it.next().is_none());
        // A line of a gigabyte with no newline is refused after the limit's bytes, not read.
        let endless = std::io::repeat(b'x').take(1 << 30);
        let mut reader = std::io::BufReader::new(endless);
        let first = lines_within(&mut reader, 1000).next().unwrap();
        assert!(matches!(first, Err(LineError::TooLong(1000))));
        assert!(reader.fill_buf().unwrap().len() < 1 << 20);
        let bad = lines_within(&[0xff, b'\n'][..], 10).next().unwrap();
        assert!(matches!(bad, Err(LineError::NotText)));
    }

    #[test]
    fn a_compressed_input_is_refused_once_it_expands_past_its_limit() {
        // 64 MB of newlines packs into about 64 kB.
        let mut packed = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        let chunk = vec![b'\n'; 1 << 20];
        for _ in 0..64 {
            packed.write_all(&chunk).unwrap();
        }
        let packed = packed.finish().unwrap();
        assert!(packed.len() < 1 << 20, "{}", packed.len());
        let capped = Capped::new(flate2::read::GzDecoder::new(&packed[..]), 10 << 20);
        let mut seen = 0usize;
        let mut error = None;
        for line in lines_within(std::io::BufReader::new(capped), 100) {
            match line {
                Ok(_) => seen += 1,
                Err(e) => error = Some(e.to_string()),
            }
        }
        assert!(seen <= 10 << 20, "{seen} lines");
        let error = error.expect("the limit is hit");
        assert!(error.contains("more than 10485760 bytes"), "{error}");
        // Exactly at the limit passes.
        let exact = Capped::new(&[b'a'; 8][..], 8);
        assert_eq!(lines_within(std::io::BufReader::new(exact), 8).count(), 1);
    }
}
