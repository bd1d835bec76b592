//! CDR as ROS 2 serialises messages (XCDR1, "plain CDR" of OMG DDS-XTypes): a 4-byte
//! encapsulation header (`00 00` big-endian, `00 01` little-endian, then two option bytes), then
//! the fields in declaration order, each primitive aligned to its own size (at most 8) counted
//! from the end of the header. Strings are a `u32` length counting their NUL, the bytes, the NUL;
//! sequences a `u32` count, then the elements; fixed arrays only the elements.
//!
//! The reader never trusts a length: a count is checked against the bytes left before anything
//! is allocated for it, so a corrupt message costs no more than its own size.

/// Why a message could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdrError {
    /// Not even the encapsulation header.
    #[error("{0} bytes: shorter than the 4-byte CDR encapsulation header")]
    NoHeader(usize),
    /// An encapsulation other than plain CDR.
    #[error("encapsulation {0:#04x} {1:#04x} is not plain CDR (XCDR1, little- or big-endian)")]
    Encapsulation(u8, u8),
    /// The message ends inside a field.
    #[error("message of {len} bytes ends inside `{field}` ({needed} bytes at byte {at})")]
    Short {
        /// The field being read.
        field: &'static str,
        /// Where it starts (bytes from the message's start).
        at: usize,
        /// What it needs.
        needed: usize,
        /// The message's length.
        len: usize,
    },
    /// A field whose value cannot be right.
    #[error("`{field}`: {what}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        what: String,
    },
}

const HEADER: usize = 4;

/// Reads one serialised message.
#[derive(Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little_endian: bool,
}

macro_rules! read_primitive {
    ($name:ident, $t:ty) => {
        #[doc = concat!("A `", stringify!($t), "`.")]
        pub fn $name(&mut self, field: &'static str) -> Result<$t, CdrError> {
            const N: usize = std::mem::size_of::<$t>();
            let bytes: [u8; N] = self.take(N, N, field)?.try_into().expect("N bytes taken");
            Ok(if self.little_endian {
                <$t>::from_le_bytes(bytes)
            } else {
                <$t>::from_be_bytes(bytes)
            })
        }
    };
}

macro_rules! read_sequence {
    ($name:ident, $t:ty) => {
        #[doc = concat!("A sequence of `", stringify!($t), "`.")]
        pub fn $name(&mut self, field: &'static str) -> Result<Vec<$t>, CdrError> {
            const N: usize = std::mem::size_of::<$t>();
            let count = self.sequence_count(field, N)?;
            let bytes = self.take(count * N, N, field)?;
            let little = self.little_endian;
            Ok(bytes
                .chunks_exact(N)
                .map(|c| {
                    let b: [u8; N] = c.try_into().expect("chunks of N");
                    if little {
                        <$t>::from_le_bytes(b)
                    } else {
                        <$t>::from_be_bytes(b)
                    }
                })
                .collect())
        }
    };
}

impl<'a> CdrReader<'a> {
    /// A reader of `message`, after checking its encapsulation header.
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        if message.len() < HEADER {
            return Err(CdrError::NoHeader(message.len()));
        }
        let little_endian = match (message[0], message[1]) {
            (0, 0) => false,
            (0, 1) => true,
            (a, b) => return Err(CdrError::Encapsulation(a, b)),
        };
        Ok(Self {
            body: &message[HEADER..],
            pos: 0,
            little_endian,
        })
    }

    /// Whether the message is little-endian.
    pub fn is_little_endian(&self) -> bool {
        self.little_endian
    }

    fn take(&mut self, n: usize, align: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        let start = self.pos.next_multiple_of(align);
        let end = start.checked_add(n).filter(|&e| e <= self.body.len());
        let Some(end) = end else {
            return Err(CdrError::Short {
                field,
                at: start + HEADER,
                needed: n,
                len: self.body.len() + HEADER,
            });
        };
        self.pos = end;
        Ok(&self.body[start..end])
    }

    read_primitive!(u8, u8);
    read_primitive!(u16, u16);
    read_primitive!(i32, i32);
    read_primitive!(u32, u32);
    read_primitive!(f32, f32);
    read_primitive!(f64, f64);
    read_sequence!(f32_sequence, f32);
    read_sequence!(f64_sequence, f64);

    /// A `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError::Invalid {
                field,
                what: format!("a bool must be 0 or 1, found {v}"),
            }),
        }
    }

    /// The element count of a sequence whose elements take at least `element_bytes` each,
    /// refused when the message cannot hold that many.
    pub fn sequence_count(
        &mut self,
        field: &'static str,
        element_bytes: usize,
    ) -> Result<usize, CdrError> {
        let count = self.u32(field)? as usize;
        let left = self.body.len() - self.pos;
        if count.saturating_mul(element_bytes.max(1)) > left {
            return Err(CdrError::Invalid {
                field,
                what: format!(
                    "{count} elements announced, but only {left} bytes are left in the message"
                ),
            });
        }
        Ok(count)
    }

    /// A sequence of bytes (`uint8[]`, `int8[]`), as they are.
    pub fn byte_sequence(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let count = self.sequence_count(field, 1)?;
        self.take(count, 1, field)
    }

    /// A fixed array of `N` `f64`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// A string (UTF-8, its NUL dropped).
    pub fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let bytes = self.byte_sequence(field)?;
        let text = match bytes.split_last() {
            None => bytes,
            Some((0, text)) => text,
            Some(_) => {
                return Err(CdrError::Invalid {
                    field,
                    what: "a string must end with NUL".into(),
                });
            }
        };
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::Invalid {
            field,
            what: "not UTF-8".into(),
        })
    }
}

/// Writes one message, little-endian unless asked.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
    little_endian: bool,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

macro_rules! write_primitive {
    ($name:ident, $t:ty) => {
        #[doc = concat!("A `", stringify!($t), "`.")]
        pub fn $name(&mut self, v: $t) -> &mut Self {
            self.align(std::mem::size_of::<$t>());
            if self.little_endian {
                self.buf.extend_from_slice(&v.to_le_bytes());
            } else {
                self.buf.extend_from_slice(&v.to_be_bytes());
            }
            self
        }
    };
}

impl CdrWriter {
    /// A little-endian message (what ROS 2 on x86 and ARM writes).
    pub fn new() -> Self {
        Self::with_endianness(true)
    }

    /// A message in the given byte order.
    pub fn with_endianness(little_endian: bool) -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&[0, u8::from(little_endian), 0, 0]);
        Self { buf, little_endian }
    }

    fn align(&mut self, n: usize) {
        let body = self.buf.len() - HEADER;
        self.buf.resize(HEADER + body.next_multiple_of(n), 0);
    }

    write_primitive!(u8, u8);
    write_primitive!(u16, u16);
    write_primitive!(i32, i32);
    write_primitive!(u32, u32);
    write_primitive!(f32, f32);
    write_primitive!(f64, f64);

    /// A `bool`.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    fn count(&mut self, n: usize) -> &mut Self {
        self.u32(u32::try_from(n).expect("a CDR sequence holds at most 2^32 - 1 elements"))
    }

    /// A string.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.count(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A sequence of bytes.
    pub fn byte_sequence(&mut self, bytes: &[u8]) -> &mut Self {
        self.count(bytes.len());
        self.buf.extend_from_slice(bytes);
        self
    }

    /// A sequence of `f32`.
    pub fn f32_sequence(&mut self, values: &[f32]) -> &mut Self {
        self.count(values.len());
        for &v in values {
            self.f32(v);
        }
        self
    }

    /// A fixed array of `f64`.
    pub fn f64_array(&mut self, values: &[f64]) -> &mut Self {
        for &v in values {
            self.f64(v);
        }
        self
    }

    /// The message's bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_end_of_the_header_in_either_byte_order() {
        for little in [true, false] {
            let mut w = CdrWriter::with_endianness(little);
            w.u8(7)
                .f64(1.5)
                .string("map")
                .f32_sequence(&[1.0, -2.5])
                .i32(-3);
            let bytes = w.finish();
            // u8 at 0, the f64 aligned to 8, the string's count at 16, "map\0" at 20, the
            // sequence's count at 24, two f32 at 28, the i32 at 36.
            assert_eq!(bytes.len(), HEADER + 40);
            let mut r = CdrReader::new(&bytes).unwrap();
            assert_eq!(r.is_little_endian(), little);
            assert_eq!(r.u8("a").unwrap(), 7);
            assert_eq!(r.f64("b").unwrap(), 1.5);
            assert_eq!(r.string("c").unwrap(), "map");
            assert_eq!(r.f32_sequence("d").unwrap(), vec![1.0, -2.5]);
            assert_eq!(r.i32("e").unwrap(), -3);
        }
    }

    #[test]
    fn a_message_cut_short_names_the_field_it_ends_in() {
        let mut w = CdrWriter::new();
        w.u32(1).f32_sequence(&[1.0, 2.0, 3.0]);
        let bytes = w.finish();
        let cut = &bytes[..bytes.len() - 2];
        let mut r = CdrReader::new(cut).unwrap();
        r.u32("count").unwrap();
        let err = r.f32_sequence("ranges").unwrap_err();
        assert!(
            matches!(
                &err,
                CdrError::Invalid {
                    field: "ranges",
                    ..
                }
            ),
            "{err}"
        );
        let mut r = CdrReader::new(&bytes[..6]).unwrap();
        let err = r.u32("count").unwrap_err();
        assert_eq!(
            err,
            CdrError::Short {
                field: "count",
                at: 4,
                needed: 4,
                len: 6
            }
        );
    }

    #[test]
    fn a_huge_count_is_refused_before_anything_is_allocated() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let bytes = w.finish();
        let err = CdrReader::new(&bytes)
            .unwrap()
            .f64_sequence("data")
            .unwrap_err();
        assert!(err.to_string().contains("4294967295 elements"), "{err}");
    }

    #[test]
    fn headers_other_than_plain_cdr_are_refused() {
        assert_eq!(CdrReader::new(&[0, 1]).unwrap_err(), CdrError::NoHeader(2));
        // PL_CDR (parameter lists) is XTypes' mutable encoding, which ROS 2 messages do not use.
        assert_eq!(
            CdrReader::new(&[0, 3, 0, 0]).unwrap_err(),
            CdrError::Encapsulation(0, 3)
        );
    }

    #[test]
    fn strings_must_end_with_nul_and_be_utf8() {
        let mut w = CdrWriter::new();
        w.byte_sequence(b"ab");
        let err = CdrReader::new(&w.finish())
            .unwrap()
            .string("frame_id")
            .unwrap_err();
        assert!(err.to_string().contains("NUL"), "{err}");
        let mut w = CdrWriter::new();
        w.byte_sequence(&[0xff, 0]);
        let err = CdrReader::new(&w.finish())
            .unwrap()
            .string("frame_id")
            .unwrap_err();
        assert!(err.to_string().contains("UTF-8"), "{err}");
    }
}
