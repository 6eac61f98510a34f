//! A plain little-endian byte encoding for the jobs and results that cross
//! from one WebAssembly instance to another ([`super::Offload`]).
//!
//! Floats travel as their IEEE bits, so a decoded job is bit-identical to the
//! encoded one and a helper computes exactly what the caller would have.
//! Lengths are `u32`; a reader checks every length against the bytes left
//! before it allocates, so a truncated or hostile buffer is an error, never a
//! panic or a huge allocation.

use crate::error::{Error, Result};

/// Appends values to a byte buffer.
#[derive(Debug, Default)]
pub struct ByteWriter {
    buf: Vec<u8>,
}

impl ByteWriter {
    /// An empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// One byte.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `u32`.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `usize` as a `u64`.
    pub fn usize(&mut self, v: usize) {
        self.buf.extend_from_slice(&(v as u64).to_le_bytes());
    }

    /// An `f64` by its bits.
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_bits().to_le_bytes());
    }

    /// A length-prefixed run of `f32`s.
    pub fn f32s(&mut self, v: &[f32]) {
        self.len(v.len());
        self.buf.reserve(v.len() * 4);
        for x in v {
            self.buf.extend_from_slice(&x.to_bits().to_le_bytes());
        }
    }

    /// A length-prefixed run of points.
    pub fn points(&mut self, v: &[[f64; 2]]) {
        self.len(v.len());
        self.buf.reserve(v.len() * 16);
        for p in v {
            self.f64(p[0]);
            self.f64(p[1]);
        }
    }

    /// A length-prefixed byte string.
    pub fn bytes(&mut self, v: &[u8]) {
        self.len(v.len());
        self.buf.extend_from_slice(v);
    }

    /// A count: `u32` (the encoded jobs are far below 4 Gi items).
    pub fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }
}

/// Reads values in the order a [`ByteWriter`] wrote them.
#[derive(Debug)]
pub struct ByteReader<'a> {
    buf: &'a [u8],
}

impl<'a> ByteReader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf }
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.buf.len()
    }

    /// The next `n` bytes.
    ///
    /// # Errors
    /// [`Error::BadInput`] when fewer are left.
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.buf.len() {
            return Err(Error::bad_input(
                "offloaded job",
                format!("{n} bytes wanted, {} left", self.buf.len()),
            ));
        }
        let (head, tail) = self.buf.split_at(n);
        self.buf = tail;
        Ok(head)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    /// One byte.
    ///
    /// # Errors
    /// [`Error::BadInput`] at the end of the bytes (as every reader here).
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    /// A `u32`.
    ///
    /// # Errors
    /// As [`ByteReader::u8`].
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    /// A `usize` written as a `u64`.
    ///
    /// # Errors
    /// As [`ByteReader::u8`]; a value above `usize::MAX`.
    pub fn usize(&mut self) -> Result<usize> {
        usize::try_from(u64::from_le_bytes(self.array()?))
            .map_err(|_| Error::bad_input("offloaded job", "a count does not fit this platform"))
    }

    /// An `f64`.
    ///
    /// # Errors
    /// As [`ByteReader::u8`].
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_bits(u64::from_le_bytes(self.array()?)))
    }

    /// A count of items of `item_bytes` each, checked against the bytes left.
    fn count(&mut self, item_bytes: usize) -> Result<usize> {
        let n = self.u32()? as usize;
        if n.saturating_mul(item_bytes) > self.buf.len() {
            return Err(Error::bad_input(
                "offloaded job",
                format!("{n} items of {item_bytes} bytes but {} bytes left", self.buf.len()),
            ));
        }
        Ok(n)
    }

    /// A length-prefixed run of `f32`s.
    ///
    /// # Errors
    /// As [`ByteReader::u8`].
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.count(4)?;
        let raw = self.take(n * 4)?;
        Ok(raw
            .chunks_exact(4)
            .map(|c| f32::from_bits(u32::from_le_bytes([c[0], c[1], c[2], c[3]])))
            .collect())
    }

    /// A length-prefixed run of points.
    ///
    /// # Errors
    /// As [`ByteReader::u8`].
    pub fn points(&mut self) -> Result<Vec<[f64; 2]>> {
        let n = self.count(16)?;
        (0..n).map(|_| Ok([self.f64()?, self.f64()?])).collect()
    }

    /// A length-prefixed byte string.
    ///
    /// # Errors
    /// As [`ByteReader::u8`].
    pub fn bytes(&mut self) -> Result<&'a [u8]> {
        let n = self.count(1)?;
        self.take(n)
    }

    /// A count written by [`ByteWriter::len`] of items at least `item_bytes` long.
    ///
    /// # Errors
    /// As [`ByteReader::u8`]; more items than the bytes left could hold.
    pub fn len(&mut self, item_bytes: usize) -> Result<usize> {
        self.count(item_bytes.max(1))
    }

    /// Checks that every byte was read.
    ///
    /// # Errors
    /// [`Error::BadInput`] when bytes are left over.
    pub fn finish(&self) -> Result<()> {
        if self.buf.is_empty() {
            Ok(())
        } else {
            Err(Error::bad_input("offloaded job", format!("{} bytes left over", self.buf.len())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_come_back_bit_for_bit() {
        let mut w = ByteWriter::new();
        w.u8(7);
        w.u32(0xDEAD_BEEF);
        w.usize(1 << 40);
        w.f64(-0.0);
        w.f64(f64::NAN);
        w.f32s(&[1.5, -3.25e-39, f32::INFINITY]);
        w.points(&[[0.1, -2.0], [1e300, 5e-324]]);
        w.bytes(b"abc");
        let bytes = w.into_bytes();
        let mut r = ByteReader::new(&bytes);
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.u32().unwrap(), 0xDEAD_BEEF);
        assert_eq!(r.usize().unwrap(), 1 << 40);
        assert_eq!(r.f64().unwrap().to_bits(), (-0.0f64).to_bits());
        assert!(r.f64().unwrap().is_nan());
        let f = r.f32s().unwrap();
        assert_eq!(f[1].to_bits(), (-3.25e-39f32).to_bits());
        assert_eq!(r.points().unwrap(), vec![[0.1, -2.0], [1e300, 5e-324]]);
        assert_eq!(r.bytes().unwrap(), b"abc");
        r.finish().unwrap();
    }

    #[test]
    fn truncated_or_inflated_lengths_are_errors() {
        let mut w = ByteWriter::new();
        w.f32s(&[1.0, 2.0, 3.0]);
        let bytes = w.into_bytes();
        for cut in 0..bytes.len() {
            assert!(ByteReader::new(&bytes[..cut]).f32s().is_err(), "cut at {cut}");
        }
        let huge = u32::MAX.to_le_bytes();
        assert!(ByteReader::new(&huge).points().is_err());
        let mut r = ByteReader::new(&bytes);
        r.u8().unwrap();
        assert!(r.finish().is_err());
    }
}
