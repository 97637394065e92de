//! OMG CDR (XCDR1), as ROS 2 serialises messages: a 4-byte encapsulation header
//! (`00 01`: little-endian, `00 00`: big-endian, two option bytes), then the fields,
//! each aligned to its own size counted from the end of the header; strings are a
//! `u32` length including the closing NUL, the bytes and the NUL; sequences a `u32`
//! count and the elements.

/// A CDR decoding error: what was read where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrError(pub String);

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Reads one CDR message.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> CdrReader<'a> {
    /// After the encapsulation header of `data`.
    pub fn new(data: &'a [u8]) -> Result<CdrReader<'a>, CdrError> {
        if data.len() < 4 {
            return Err(CdrError(format!(
                "{} bytes: too short for a CDR message (4-byte header)",
                data.len()
            )));
        }
        let little = match (data[0], data[1]) {
            (0, 1) | (0, 3) => true,
            (0, 0) | (0, 2) => false,
            (a, b) => {
                return Err(CdrError(format!(
                    "unknown CDR encapsulation {a:#04x} {b:#04x} (this reads plain CDR, little or big endian)"
                )))
            }
        };
        Ok(CdrReader {
            data: &data[4..],
            pos: 0,
            little,
        })
    }

    /// `n` bytes, aligned to `align` (a primitive's own size; 1 for a string's bytes).
    fn take(&mut self, n: usize, align: usize, what: &str) -> Result<&'a [u8], CdrError> {
        if align > 1 {
            self.pos = self.pos.div_ceil(align) * align;
        }
        if self.pos + n > self.data.len() {
            return Err(CdrError(format!(
                "the message ends at byte {} before its {what}",
                self.data.len() + 4
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// A `u8`.
    pub fn u8(&mut self, what: &str) -> Result<u8, CdrError> {
        Ok(self.take(1, 1, what)?[0])
    }

    /// A `u32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, CdrError> {
        let b: [u8; 4] = self.take(4, 4, what)?.try_into().expect("4 bytes");
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// An `i32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, CdrError> {
        Ok(self.u32(what)? as i32)
    }

    /// An `f32`.
    pub fn f32(&mut self, what: &str) -> Result<f32, CdrError> {
        Ok(f32::from_bits(self.u32(what)?))
    }

    /// An `f64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, CdrError> {
        let b: [u8; 8] = self.take(8, 8, what)?.try_into().expect("8 bytes");
        Ok(f64::from_bits(if self.little {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        }))
    }

    /// A string.
    pub fn string(&mut self, what: &str) -> Result<String, CdrError> {
        let n = self.u32(what)? as usize;
        if n > self.data.len() {
            return Err(CdrError(format!(
                "{what}: a string of {n} bytes in a {}-byte message",
                self.data.len() + 4
            )));
        }
        let b = self.take(n, 1, what)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| CdrError(format!("{what} is not UTF-8")))
    }

    /// A sequence length (checked against what is left).
    pub fn count(&mut self, what: &str, min_elem_bytes: usize) -> Result<usize, CdrError> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_elem_bytes.max(1)) > self.data.len() {
            return Err(CdrError(format!(
                "{what}: {n} elements cannot fit in a {}-byte message",
                self.data.len() + 4
            )));
        }
        Ok(n)
    }
}

/// Writes one CDR message (little-endian), for writing bags.
#[derive(Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// An empty little-endian message.
    pub fn new() -> CdrWriter {
        CdrWriter { buf: Vec::new() }
    }

    fn align(&mut self, n: usize) {
        while self.buf.len() % n != 0 {
            self.buf.push(0);
        }
    }

    /// A `u8`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// A `u32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An `i32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.u32(v as u32)
    }

    /// An `f32`.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.u32(v.to_bits())
    }

    /// An `f64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_bits().to_le_bytes());
        self
    }

    /// A string.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// The message with its encapsulation header.
    pub fn finish(&self) -> Vec<u8> {
        let mut out = vec![0, 1, 0, 0];
        out.extend_from_slice(&self.buf);
        out
    }
}
