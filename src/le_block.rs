//! Vectors of fixed-width values (de)serialised as one block of little-endian bytes.
//!
//! Every agent decodes every peer's footprint readings each tick, and the world decodes the
//! sampled agents' map snapshots; value by value, a serde format spends a call (and, for
//! integers, a varint) per element, while a block decodes at the speed of a copy. Use it as
//! `#[serde(with = "crate::le_block")]` on a `Vec<T>` field whose `T` is an [`LeItem`]. A block
//! whose length is not a whole number of items is an error. Self-describing formats (JSON) carry
//! the block as a list of bytes.

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserializer, Serializer};

/// A value with a fixed little-endian encoding of [`LeItem::SIZE`] bytes.
pub trait LeItem: Sized {
    /// Bytes per value.
    const SIZE: usize;
    /// Append the value's bytes.
    fn put(&self, out: &mut Vec<u8>);
    /// Read a value from exactly [`LeItem::SIZE`] bytes.
    fn get(b: &[u8]) -> Self;
    /// Read a whole block (its length a multiple of [`LeItem::SIZE`]).
    fn get_all(b: &[u8]) -> Vec<Self> {
        b.chunks_exact(Self::SIZE).map(Self::get).collect()
    }
    /// Append the bytes of every value of `v`.
    fn put_all(v: &[Self], out: &mut Vec<u8>) {
        for x in v {
            x.put(out);
        }
    }
}

impl LeItem for f32 {
    const SIZE: usize = 4;
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
    // Whole arrays, not slices: these two compile to a copy.
    fn get_all(b: &[u8]) -> Vec<Self> {
        b.as_chunks::<4>().0.iter().map(|&c| f32::from_le_bytes(c)).collect()
    }
    fn put_all(v: &[Self], out: &mut Vec<u8>) {
        let start = out.len();
        out.resize(start + 4 * v.len(), 0);
        for (c, x) in out[start..].as_chunks_mut::<4>().0.iter_mut().zip(v) {
            *c = x.to_le_bytes();
        }
    }
}

impl LeItem for u8 {
    const SIZE: usize = 1;
    fn put(&self, out: &mut Vec<u8>) {
        out.push(*self);
    }
    fn get(b: &[u8]) -> Self {
        b[0]
    }
}

/// Serialise `v` as one byte block.
pub fn serialize<T: LeItem, S: Serializer>(v: &[T], s: S) -> Result<S::Ok, S::Error> {
    let mut bytes = Vec::with_capacity(v.len() * T::SIZE);
    T::put_all(v, &mut bytes);
    s.serialize_bytes(&bytes)
}

/// Deserialise a byte block written by [`serialize`].
pub fn deserialize<'de, T: LeItem, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
    d.deserialize_bytes(Block(std::marker::PhantomData))
}

struct Block<T>(std::marker::PhantomData<T>);

impl<'de, T: LeItem> Visitor<'de> for Block<T> {
    type Value = Vec<T>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "a block of little-endian values of {} bytes each", T::SIZE)
    }

    fn visit_bytes<E: de::Error>(self, b: &[u8]) -> Result<Vec<T>, E> {
        if !b.len().is_multiple_of(T::SIZE) {
            return Err(E::invalid_length(b.len(), &self));
        }
        Ok(T::get_all(b))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
        let mut b = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
        while let Some(x) = seq.next_element::<u8>()? {
            b.push(x);
        }
        self.visit_bytes(&b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// A whole block reads and writes as its values one by one do.
        ///
        /// Any bit pattern (NaNs included) is kept.
        #[test]
        fn blocks_equal_their_values_one_by_one(bits in proptest::collection::vec(proptest::num::u32::ANY, 0..70)) {
            let v: Vec<f32> = bits.iter().map(|&b| f32::from_bits(b)).collect();
            let mut one_by_one = Vec::new();
            for x in &v {
                x.put(&mut one_by_one);
            }
            let mut whole = vec![9u8];
            f32::put_all(&v, &mut whole);
            proptest::prop_assert_eq!(&whole[1..], &one_by_one[..]);
            let back: Vec<u32> = f32::get_all(&one_by_one).iter().map(|x| x.to_bits()).collect();
            proptest::prop_assert_eq!(back, bits);
            let bytes: Vec<u8> = one_by_one.clone();
            let mut b = Vec::new();
            u8::put_all(&bytes, &mut b);
            proptest::prop_assert_eq!(u8::get_all(&b), bytes);
        }
    }
}
