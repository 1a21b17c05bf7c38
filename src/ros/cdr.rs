//! Little-endian CDR (XCDR1, as ROS 2 puts it on the wire and in MCAP) written into a byte
//! vector: the encoding of `cdr_encoding`'s serializer, byte for byte (unit test
//! `the_same_bytes_as_cdr_encoding` over every message type), without its per-value detour
//! through `io::Write` and a byte counter. The node serialises every output it records
//! (~2200 messages and ~1.8 MB of CDR per simulated second); through `cdr_encoding` that was
//! about a sixth of its output thread.
//!
//! The rules (OMG CDR, 15.3): every primitive aligned to its size relative to the start of
//! the body; a sequence is its `u32` element count then its elements; a string its `u32`
//! length including the terminating NUL, its bytes and the NUL; structs and tuples their
//! fields in order without a header; enum variants as `u32` indices; `None` as `u32` 0,
//! `Some(x)` as `u32` 1 then `x`.

use serde::ser::{self, Serialize};

/// Why a value could not be written: a sequence or map of unknown length (CDR writes the
/// length first) or a serde `custom` error of a `Serialize` implementation.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("CDR needs the length of a sequence or map before its elements")]
    UnknownLength,
    #[error("{0}")]
    Custom(String),
}

impl ser::Error for CdrError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        CdrError::Custom(msg.to_string())
    }
}

/// Appends the CDR body of `value` to `out`, aligned relative to `body_start` (the index in
/// `out` where the body begins, after any encapsulation header).
pub fn write_body<T: Serialize + ?Sized>(
    out: &mut Vec<u8>,
    body_start: usize,
    value: &T,
) -> Result<(), CdrError> {
    value.serialize(&mut CdrWriter { out, body_start })
}

/// A primitive that CDR writes as its little-endian bytes, aligned to its size.
pub trait Primitive: bytemuck::Pod {
    /// The value whose bytes in memory are this value's little-endian bytes.
    fn to_le(self) -> Self;
}

macro_rules! primitive {
    ($($ty:ty => $bits:ty),*) => {$(
        impl Primitive for $ty {
            #[inline(always)]
            fn to_le(self) -> Self {
                bytemuck::cast(<$bits>::to_le(bytemuck::cast(self)))
            }
        }
    )*};
}

primitive!(u8 => u8, u16 => u16, u32 => u32, u64 => u64, f32 => u32, f64 => u64);

/// Appends a sequence of primitives as [`write_body`] writes a `Vec` of them (its `u32` count,
/// the padding before the first element, the elements), the elements copied in one piece
/// instead of one serde call each: for the node's sample arrays, thousands of values per
/// message.
pub fn write_sequence<T: Primitive>(out: &mut Vec<u8>, body_start: usize, values: &[T]) {
    let mut writer = CdrWriter { out, body_start };
    writer.put((values.len() as u32).to_le_bytes());
    if values.is_empty() {
        return;
    }
    writer.align(std::mem::size_of::<T>());
    if cfg!(target_endian = "little") {
        out.extend_from_slice(bytemuck::cast_slice(values));
    } else {
        for &value in values {
            out.extend_from_slice(bytemuck::bytes_of(&value.to_le()));
        }
    }
}

struct CdrWriter<'a> {
    out: &'a mut Vec<u8>,
    body_start: usize,
}

impl CdrWriter<'_> {
    /// Zero padding up to the next multiple of `size` (a power of two) within the body.
    #[inline(always)]
    fn align(&mut self, size: usize) {
        let misalignment = (self.out.len() - self.body_start) & (size - 1);
        if misalignment != 0 {
            self.out.resize(self.out.len() + size - misalignment, 0);
        }
    }

    #[inline(always)]
    fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        self.align(N);
        self.out.extend_from_slice(&bytes);
    }

    fn length(&mut self, len: Option<usize>) -> Result<(), CdrError> {
        let len = len.ok_or(CdrError::UnknownLength)?;
        self.put((len as u32).to_le_bytes());
        Ok(())
    }
}

impl<'a> ser::Serializer for &mut CdrWriter<'a> {
    type Ok = ();
    type Error = CdrError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    fn serialize_bool(self, v: bool) -> Result<(), CdrError> {
        self.out.push(v as u8);
        Ok(())
    }
    fn serialize_i8(self, v: i8) -> Result<(), CdrError> {
        self.out.push(v as u8);
        Ok(())
    }
    fn serialize_u8(self, v: u8) -> Result<(), CdrError> {
        self.out.push(v);
        Ok(())
    }
    fn serialize_i16(self, v: i16) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_u16(self, v: u16) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_i32(self, v: i32) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_u32(self, v: u32) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_i64(self, v: i64) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_u64(self, v: u64) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_u128(self, v: u128) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_f32(self, v: f32) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    fn serialize_f64(self, v: f64) -> Result<(), CdrError> {
        self.put(v.to_le_bytes());
        Ok(())
    }
    /// A Rust `char` is a 32-bit code point (an IDL `char` is a `u8` here).
    fn serialize_char(self, v: char) -> Result<(), CdrError> {
        self.put((v as u32).to_le_bytes());
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), CdrError> {
        self.put((v.len() as u32 + 1).to_le_bytes());
        self.out.extend_from_slice(v.as_bytes());
        self.out.push(0);
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<(), CdrError> {
        self.put((v.len() as u32).to_le_bytes());
        self.out.extend_from_slice(v);
        Ok(())
    }
    fn serialize_none(self) -> Result<(), CdrError> {
        self.serialize_u32(0)
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), CdrError> {
        self.put(1u32.to_le_bytes());
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), CdrError> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), CdrError> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
    ) -> Result<(), CdrError> {
        self.serialize_u32(index)
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), CdrError> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        value: &T,
    ) -> Result<(), CdrError> {
        self.put(index.to_le_bytes());
        value.serialize(self)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self, CdrError> {
        self.length(len)?;
        // Room for a sequence of doubles, the largest the messages carry.
        self.out.reserve(8 * len.unwrap_or(0));
        Ok(self)
    }
    fn serialize_tuple(self, _: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, CdrError> {
        self.put(index.to_le_bytes());
        Ok(self)
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Self, CdrError> {
        self.length(len)?;
        Ok(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, CdrError> {
        self.put(index.to_le_bytes());
        Ok(self)
    }
    fn is_human_readable(&self) -> bool {
        false
    }
}

/// The compound serializers: each element or field in order, nothing around them.
macro_rules! in_order {
    ($($trait:ident :: $method:ident ($($key:ty)?)),* $(,)?) => {$(
        impl<'a> ser::$trait for &mut CdrWriter<'a> {
            type Ok = ();
            type Error = CdrError;
            #[inline(always)]
            fn $method<T: Serialize + ?Sized>(
                &mut self,
                $(_: $key,)?
                value: &T,
            ) -> Result<(), CdrError> {
                value.serialize(&mut **self)
            }
            fn end(self) -> Result<(), CdrError> {
                Ok(())
            }
        }
    )*};
}

in_order!(
    SerializeSeq::serialize_element(),
    SerializeTuple::serialize_element(),
    SerializeTupleStruct::serialize_field(),
    SerializeTupleVariant::serialize_field(),
    SerializeStruct::serialize_field(&'static str),
    SerializeStructVariant::serialize_field(&'static str),
);

impl<'a> ser::SerializeMap for &mut CdrWriter<'a> {
    type Ok = ();
    type Error = CdrError;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), CdrError> {
        key.serialize(&mut **self)
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), CdrError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), CdrError> {
        Ok(())
    }
}
