//! The field layout every message carries: names, byte offsets and scalar types. It is what lets
//! the recorder, `--describe`, `connect.json` and foreign-language participants handle any topic
//! without knowing its Rust type.

use super::Reject;
use core::fmt;
use serde::{Deserialize, Serialize};

/// The scalar types a message field may have (alone or as a fixed-size array).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// `u8`.
    U8,
    /// `u16`.
    U16,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `i8`.
    I8,
    /// `i16`.
    I16,
    /// `i32`.
    I32,
    /// `i64`.
    I64,
    /// `f32`.
    F32,
    /// `f64`.
    F64,
}

impl Scalar {
    /// Every scalar type.
    pub const ALL: [Scalar; 10] = [
        Scalar::U8,
        Scalar::U16,
        Scalar::U32,
        Scalar::U64,
        Scalar::I8,
        Scalar::I16,
        Scalar::I32,
        Scalar::I64,
        Scalar::F32,
        Scalar::F64,
    ];

    /// Its Rust name (`"f64"`), as layouts spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Scalar::U8 => "u8",
            Scalar::U16 => "u16",
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::I8 => "i8",
            Scalar::I16 => "i16",
            Scalar::I32 => "i32",
            Scalar::I64 => "i64",
            Scalar::F32 => "f32",
            Scalar::F64 => "f64",
        }
    }

    /// Its size, bytes.
    pub const fn size(self) -> usize {
        match self {
            Scalar::U8 | Scalar::I8 => 1,
            Scalar::U16 | Scalar::I16 => 2,
            Scalar::U32 | Scalar::I32 | Scalar::F32 => 4,
            Scalar::U64 | Scalar::I64 | Scalar::F64 => 8,
        }
    }

    /// The scalar whose [`Scalar::name`] is `s`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The value of this scalar at `at` in `b`, big- or little-endian, as f64 (the raw ports'
    /// checks and the gateways' conversions read fields through this one place).
    pub fn read(self, b: &[u8], at: usize, big: bool) -> f64 {
        let mut x = [0u8; 8];
        let n = self.size();
        x[..n].copy_from_slice(&b[at..at + n]);
        if big != cfg!(target_endian = "big") {
            x[..n].reverse();
        }
        match self {
            Scalar::U8 => x[0] as f64,
            Scalar::I8 => x[0] as i8 as f64,
            Scalar::U16 => u16::from_ne_bytes([x[0], x[1]]) as f64,
            Scalar::I16 => i16::from_ne_bytes([x[0], x[1]]) as f64,
            Scalar::U32 => u32::from_ne_bytes([x[0], x[1], x[2], x[3]]) as f64,
            Scalar::I32 => i32::from_ne_bytes([x[0], x[1], x[2], x[3]]) as f64,
            Scalar::F32 => f32::from_ne_bytes([x[0], x[1], x[2], x[3]]) as f64,
            Scalar::U64 => u64::from_ne_bytes(x) as f64,
            Scalar::I64 => i64::from_ne_bytes(x) as f64,
            Scalar::F64 => f64::from_ne_bytes(x),
        }
    }
}

/// A field's type: a scalar, or a fixed-size array of one (`len > 1` or `array`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldType {
    /// The element type.
    pub scalar: Scalar,
    /// Number of elements; 1 for a plain scalar.
    pub len: usize,
    /// Declared as an array (`f64[1]` is an array of one, `f64` is not).
    pub array: bool,
}

impl FieldType {
    /// Its size, bytes.
    pub const fn size(&self) -> usize {
        self.scalar.size() * self.len
    }

    /// Parses `f64` or `f64[3]`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.split_once('[') {
            None => Scalar::parse(s).map(|scalar| Self {
                scalar,
                len: 1,
                array: false,
            }),
            Some((head, rest)) => {
                let len: usize = rest.strip_suffix(']')?.parse().ok()?;
                Some(Self {
                    scalar: Scalar::parse(head)?,
                    len,
                    array: true,
                })
            }
        }
    }
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.array {
            write!(f, "{}[{}]", self.scalar.name(), self.len)
        } else {
            f.write_str(self.scalar.name())
        }
    }
}

impl Serialize for FieldType {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for FieldType {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::parse(&s).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "`{s}` is not a field type (u8…u64, i8…i64, f32, f64, or an array such as f64[3])"
            ))
        })
    }
}

/// One field of a message, as declared (header fields are added by [`MessageLayout::of`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// The field's name.
    pub name: &'static str,
    /// Byte offset within the message.
    pub offset: usize,
    /// The field's type.
    pub ty: FieldType,
}

/// A field in a [`MessageLayout`]: flattened name (`header.seq`), offset and type.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutField {
    /// The flattened name (`header.seq`, or the payload field's name).
    pub name: String,
    /// Byte offset within the message.
    pub offset: usize,
    /// The field's type (`"type"` in JSON).
    #[serde(rename = "type")]
    pub ty: FieldType,
}

/// Everything a foreign process needs to read or write a message: its iceoryx2 type name, size,
/// alignment and every field, header included.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MessageLayout {
    /// The versioned iceoryx2 type name (see [`Message::TYPE_NAME`](super::Message::TYPE_NAME)).
    pub type_name: String,
    /// Size of the message, bytes.
    pub size: usize,
    /// Alignment of the message, bytes.
    pub align: usize,
    /// Every field, header first, in declaration order.
    pub fields: Vec<LayoutField>,
}

impl MessageLayout {
    /// The layout of message type `T`: its header's fields, then its payload's.
    pub fn of<T: super::Message>() -> Self {
        let header = super::Header::FIELDS.iter().map(|f| LayoutField {
            name: format!("header.{}", f.name),
            offset: f.offset,
            ty: f.ty,
        });
        let payload = T::FIELDS.iter().map(|f| LayoutField {
            name: f.name.to_string(),
            offset: f.offset,
            ty: f.ty,
        });
        Self {
            type_name: T::TYPE_NAME.to_string(),
            size: core::mem::size_of::<T>(),
            align: core::mem::align_of::<T>(),
            fields: header.chain(payload).collect(),
        }
    }

    /// Why two layouts of one type name are not the same wire format, if they are not.
    pub fn mismatch(&self, other: &MessageLayout) -> Option<String> {
        if self.type_name != other.type_name {
            return Some(format!(
                "type `{}` is not `{}`",
                self.type_name, other.type_name
            ));
        }
        if (self.size, self.align) != (other.size, other.align) {
            return Some(format!(
                "`{}` is {} bytes aligned to {} on one side and {} bytes aligned to {} on the other",
                self.type_name, self.size, self.align, other.size, other.align
            ));
        }
        for (a, b) in self.fields.iter().zip(&other.fields) {
            if a != b {
                return Some(format!(
                    "`{}` field `{}` ({} at {}) differs from `{}` ({} at {})",
                    self.type_name, a.name, a.ty, a.offset, b.name, b.ty, b.offset
                ));
            }
        }
        if self.fields.len() != other.fields.len() {
            return Some(format!(
                "`{}` has {} fields on one side and {} on the other",
                self.type_name,
                self.fields.len(),
                other.fields.len()
            ));
        }
        None
    }

    /// Fields lie inside the message, in order, without overlap, and the size is a multiple of
    /// the alignment.
    pub fn check(&self) -> Result<(), String> {
        if self.type_name.is_empty() {
            return Err("empty type_name".into());
        }
        if self.align == 0 || !self.align.is_power_of_two() || self.size % self.align != 0 {
            return Err(format!(
                "`{}`: size {} and align {} are not a valid layout",
                self.type_name, self.size, self.align
            ));
        }
        let mut end = 0;
        for f in &self.fields {
            if f.offset < end || f.offset + f.ty.size() > self.size {
                return Err(format!(
                    "`{}`: field `{}` at offset {} overlaps another or lies outside the {} bytes",
                    self.type_name, f.name, f.offset, self.size
                ));
            }
            end = f.offset + f.ty.size();
        }
        Ok(())
    }

    /// CSV column names of the payload (header excluded): arrays give one column per element.
    pub fn csv_columns<T: super::Message>() -> Vec<String> {
        let mut out = Vec::new();
        for f in T::FIELDS {
            if f.ty.array {
                out.extend((0..f.ty.len).map(|i| format!("{}[{i}]", f.name)));
            } else {
                out.push(f.name.to_string());
            }
        }
        out
    }
}

impl MessageLayout {
    /// CSV column names of the payload (fields not under `header.`): arrays give one column per
    /// element. Equal to [`MessageLayout::csv_columns`] of the type the layout describes.
    pub fn payload_columns(&self) -> Vec<String> {
        let mut out = Vec::new();
        for f in self
            .fields
            .iter()
            .filter(|f| !f.name.starts_with("header."))
        {
            if f.ty.array {
                out.extend((0..f.ty.len).map(|i| format!("{}[{i}]", f.name)));
            } else {
                out.push(f.name.clone());
            }
        }
        out
    }

    /// Appends `,value` for every payload element of `bytes` (a whole message of this layout),
    /// exactly as the typed [`Message::write_csv`](super::Message::write_csv) writes it.
    /// Where field `name` is and what it holds: `bank_rad`, `header.flags`, or an array's
    /// element `direction[1]`.
    pub fn locate(&self, name: &str) -> Option<(usize, Scalar)> {
        let (base, index) = match name.strip_suffix(']').and_then(|n| n.split_once('[')) {
            Some((b, i)) => (b, Some(i.parse::<usize>().ok()?)),
            None => (name, None),
        };
        let f = self.fields.iter().find(|f| f.name == base)?;
        let i = match (index, f.ty.array) {
            (None, false) => 0,
            (Some(i), true) if i < f.ty.len => i,
            _ => return None,
        };
        Some((f.offset + i * f.ty.scalar.size(), f.ty.scalar))
    }

    /// The value of field `name` (see [`MessageLayout::locate`]) in `bytes`, as f64.
    pub fn value_of(&self, bytes: &[u8], name: &str) -> Option<f64> {
        let (at, s) = self.locate(name)?;
        (bytes.len() >= at + s.size()).then(|| s.read(bytes, at, cfg!(target_endian = "big")))
    }

    /// Appends `,value` for every payload scalar (not the header) of the message in `bytes`, in
    /// [`MessageLayout::payload_columns`] order: the raw-bytes counterpart of
    /// [`Message::write_csv`](super::Message::write_csv).
    pub fn write_csv_payload(&self, bytes: &[u8], out: &mut String) {
        for f in self
            .fields
            .iter()
            .filter(|f| !f.name.starts_with("header."))
        {
            for i in 0..f.ty.len {
                write_scalar(bytes, f.offset + i * f.ty.scalar.size(), f.ty.scalar, out);
            }
        }
    }
}

/// Appends `,value` of the scalar at `offset` (native byte order), formatted as its own type.
fn write_scalar(bytes: &[u8], offset: usize, s: Scalar, out: &mut String) {
    out.push(',');
    push_scalar(bytes, offset, s, out);
}

/// Appends the scalar at `offset` (native byte order) as text: integers in decimal, floats in
/// their shortest round-trip form (equal text = equal bits; always with a fraction or an
/// exponent; `NaN`, `inf`, `-inf` when not finite). The one number format of CSV and JSON.
pub(crate) fn push_scalar(bytes: &[u8], offset: usize, s: Scalar, out: &mut String) {
    let b = &bytes[offset..offset + s.size()];
    let mut int = itoa::Buffer::new();
    let mut float = ryu::Buffer::new();
    let text = match s {
        Scalar::U8 => int.format(b[0]),
        Scalar::I8 => int.format(b[0] as i8),
        Scalar::U16 => int.format(u16::from_ne_bytes([b[0], b[1]])),
        Scalar::I16 => int.format(i16::from_ne_bytes([b[0], b[1]])),
        Scalar::U32 => int.format(u32::from_ne_bytes(b.try_into().unwrap())),
        Scalar::I32 => int.format(i32::from_ne_bytes(b.try_into().unwrap())),
        Scalar::U64 => int.format(u64::from_ne_bytes(b.try_into().unwrap())),
        Scalar::I64 => int.format(i64::from_ne_bytes(b.try_into().unwrap())),
        Scalar::F32 => float.format(f32::from_ne_bytes(b.try_into().unwrap())),
        Scalar::F64 => float.format(f64::from_ne_bytes(b.try_into().unwrap())),
    };
    out.push_str(text);
}

/// A type a message field may have. Implemented for the ten scalars and arrays of them.
pub trait Field: Copy {
    /// The field type this Rust type is laid out as.
    const TYPE: FieldType;
    /// Appends `,value` per element; f64 in shortest round-trip form (equal text = equal bits).
    fn write_csv(&self, out: &mut String);
    /// Finite and |value| ≤ `limit`, per element.
    fn check(&self, name: &'static str, limit: f64) -> Result<(), Reject>;
}

macro_rules! scalar_field {
    ($($t:ty => $s:ident),*) => {$(
        impl Field for $t {
            const TYPE: FieldType = FieldType { scalar: Scalar::$s, len: 1, array: false };
            #[inline]
            fn write_csv(&self, out: &mut String) {
                write_scalar(&self.to_ne_bytes(), 0, Scalar::$s, out);
            }
            #[inline]
            fn check(&self, name: &'static str, limit: f64) -> Result<(), Reject> {
                super::check_range(name, *self as f64, limit)
            }
        }
    )*};
}
scalar_field!(u8 => U8, u16 => U16, u32 => U32, u64 => U64, i8 => I8, i16 => I16, i32 => I32,
    i64 => I64, f32 => F32, f64 => F64);

impl<T: Field, const N: usize> Field for [T; N] {
    const TYPE: FieldType = FieldType {
        scalar: T::TYPE.scalar,
        len: N,
        array: true,
    };
    #[inline]
    fn write_csv(&self, out: &mut String) {
        for v in self {
            v.write_csv(out);
        }
    }
    #[inline]
    fn check(&self, name: &'static str, limit: f64) -> Result<(), Reject> {
        self.iter().try_for_each(|v| v.check(name, limit))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::message! {
        #[type_name("test.Mixed.v1")]
        /// Every scalar kind, and an array.
        pub struct Mixed {
            pub a: f64,
            pub b: [f32; 3],
            pub c: i16,
            pub d: u8,
            pub e: i8,
            pub f: u32,
            pub g: i64,
        }
    }

    #[test]
    fn bytes_decode_to_the_typed_csv() {
        use crate::msg::Message;
        let m = Mixed {
            a: 0.1 + 0.2,
            b: [1.5e-7, -3.0, f32::MAX],
            c: -12345,
            d: 250,
            e: -100,
            f: 4_000_000_000,
            g: i64::MIN,
            ..Default::default()
        };
        let layout = Mixed::layout();
        layout.check().unwrap();
        assert_eq!(
            layout.payload_columns(),
            MessageLayout::csv_columns::<Mixed>()
        );
        // SAFETY: Mixed is plain old data; its padding bytes are zero (Default, then fields).
        let bytes = unsafe {
            core::slice::from_raw_parts(
                &m as *const Mixed as *const u8,
                core::mem::size_of::<Mixed>(),
            )
        };
        let (mut typed, mut raw) = (String::new(), String::new());
        m.write_csv(&mut typed);
        layout.write_csv_payload(bytes, &mut raw);
        assert_eq!(raw, typed);
        assert!(raw.starts_with(",0.30000000000000004,"), "{raw}");
    }

    #[test]
    fn field_types_print_and_parse() {
        for s in [
            "u8", "u16", "u32", "u64", "i8", "i16", "i32", "i64", "f32", "f64", "f64[3]", "u32[2]",
        ] {
            assert_eq!(FieldType::parse(s).unwrap().to_string(), s);
        }
        assert_eq!(<[f64; 9] as Field>::TYPE.size(), 72);
        for bad in ["f128", "f64[", "f64[x]", "", "[3]"] {
            assert!(FieldType::parse(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn integer_ranges_are_checked_too() {
        assert!(3u32.check("mode", 2.0).is_err());
        assert!(2u32.check("mode", 2.0).is_ok());
        assert!([1.0f64, f64::NAN].check("v", 10.0).is_err());
    }
}
