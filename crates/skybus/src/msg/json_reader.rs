//! Reading JSON messages back into their bytes without building a JSON tree: the layout's
//! fields compiled once into a tree of keys ([`JsonReader`]), and each message's text walked
//! against it, every value written straight into the message. It accepts and refuses exactly
//! what [`MessageLayout::bytes_from_json`] does (every field present, of its type and in range;
//! other keys ignored; `null` a NaN float: both write values with [`put`]), so replay and the bundles' evaluators can read a
//! long recording's JSON messages several times faster.

use super::{MessageLayout, Scalar};
use serde::de::{DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::fmt;

/// A layout's JSON messages, compiled for reading many of them.
#[derive(Debug, Clone)]
pub struct JsonReader {
    type_name: String,
    size: usize,
    root: Node,
    /// Dotted name of every field, by index.
    names: Vec<String>,
}

#[derive(Debug, Clone)]
enum Node {
    /// A JSON object: its keys, in the layout's order.
    Object(Vec<(String, Node)>),
    /// A field: its index, offset, scalar type, and `Some(len)` if an array.
    Field(usize, usize, Scalar, Option<usize>),
}

impl MessageLayout {
    /// This layout's fields compiled for reading JSON messages ([`JsonReader::read`]).
    pub fn json_reader(&self) -> JsonReader {
        let mut root = Vec::new();
        for (i, f) in self.fields.iter().enumerate() {
            let leaf = Node::Field(i, f.offset, f.ty.scalar, f.ty.array.then_some(f.ty.len));
            insert(&mut root, &f.name, leaf);
        }
        JsonReader {
            type_name: self.type_name.clone(),
            size: self.size,
            root: Node::Object(root),
            names: self.fields.iter().map(|f| f.name.clone()).collect(),
        }
    }
}

fn insert(level: &mut Vec<(String, Node)>, name: &str, leaf: Node) {
    match name.split_once('.') {
        None => level.push((name.to_string(), leaf)),
        Some((head, rest)) => {
            let at = match level.iter().position(|(k, _)| k == head) {
                Some(at) => at,
                None => {
                    level.push((head.to_string(), Node::Object(Vec::new())));
                    level.len() - 1
                }
            };
            if let Node::Object(children) = &mut level[at].1 {
                insert(children, rest, leaf);
            }
        }
    }
}

impl JsonReader {
    /// Fills `out` (a whole message of this layout, zeroed first) from one JSON message's text.
    pub fn read(&self, text: &[u8], out: &mut [u8]) -> Result<(), String> {
        check_len(&self.type_name, self.size, out)?;
        let mut seen = vec![false; self.names.len()];
        let mut de = serde_json::Deserializer::from_slice(text);
        let walk = Walk {
            reader: self,
            node: &self.root,
            out,
            seen: &mut seen,
        };
        walk.deserialize(&mut de)
            .and_then(|()| de.end())
            .map_err(|e| e.to_string())?;
        match seen.iter().position(|s| !s) {
            Some(i) => Err(format!(
                "`{}`: field `{}` is missing",
                self.type_name, self.names[i]
            )),
            None => Ok(()),
        }
    }
}

/// `out` must be a whole message of `type_name` (`size` bytes); it is zeroed.
pub(super) fn check_len(type_name: &str, size: usize, out: &mut [u8]) -> Result<(), String> {
    if out.len() != size {
        return Err(format!("{} bytes for `{type_name}` of {size}", out.len()));
    }
    out.fill(0);
    Ok(())
}

/// One node of the key tree against the JSON value at hand.
struct Walk<'r, 'o> {
    reader: &'r JsonReader,
    node: &'r Node,
    out: &'o mut [u8],
    seen: &'o mut [bool],
}

impl<'de> DeserializeSeed<'de> for Walk<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        match self.node {
            Node::Object(_) => d.deserialize_map(self),
            Node::Field(_, _, _, Some(_)) => d.deserialize_seq(self),
            Node::Field(..) => d.deserialize_any(self),
        }
    }
}

impl Walk<'_, '_> {
    fn field_error<E: serde::de::Error>(&self, why: impl fmt::Display) -> E {
        match self.node {
            Node::Field(i, ..) => E::custom(format!(
                "`{}`: field `{}`: {why}",
                self.reader.type_name, self.reader.names[*i]
            )),
            Node::Object(_) => E::custom(format!("`{}`: {why}", self.reader.type_name)),
        }
    }

    fn put<E: serde::de::Error>(&mut self, k: usize, v: Number) -> Result<(), E> {
        let Node::Field(i, offset, scalar, _) = *self.node else {
            return Err(self.field_error("is an object, not a value"));
        };
        let at = offset + k * scalar.size();
        put(v, scalar, &mut self.out[at..at + scalar.size()])
            .map_err(|why| self.field_error(why))?;
        self.seen[i] = true;
        Ok(())
    }
}

impl<'de> Visitor<'de> for Walk<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self.node {
            Node::Object(_) => write!(f, "an object of `{}`", self.reader.type_name),
            Node::Field(_, _, _, Some(n)) => write!(f, "an array of {n}"),
            Node::Field(..) => f.write_str("a number"),
        }
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let Node::Object(children) = self.node else {
            return Err(self.field_error("is not a value"));
        };
        while let Some(at) = map.next_key_seed(Key(children))? {
            match at {
                Some(at) => map.next_value_seed(Walk {
                    reader: self.reader,
                    node: &children[at].1,
                    out: &mut *self.out,
                    seen: &mut *self.seen,
                })?,
                None => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        Ok(())
    }

    fn visit_seq<A: SeqAccess<'de>>(mut self, mut seq: A) -> Result<(), A::Error> {
        let Node::Field(.., Some(len)) = *self.node else {
            return Err(self.field_error("is an array"));
        };
        let not_array = |w: &Self| w.field_error(format!("is not an array of {len}"));
        for k in 0..len {
            match seq.next_element::<Number>()? {
                Some(v) => self.put(k, v)?,
                None => return Err(not_array(&self)),
            }
        }
        if seq.next_element::<IgnoredAny>()?.is_some() {
            return Err(not_array(&self));
        }
        Ok(())
    }

    fn visit_u64<E: serde::de::Error>(mut self, v: u64) -> Result<(), E> {
        self.put(0, Number::U(v))
    }
    fn visit_i64<E: serde::de::Error>(mut self, v: i64) -> Result<(), E> {
        self.put(0, Number::I(v))
    }
    fn visit_f64<E: serde::de::Error>(mut self, v: f64) -> Result<(), E> {
        self.put(0, Number::F(v))
    }
    fn visit_unit<E: serde::de::Error>(mut self) -> Result<(), E> {
        self.put(0, Number::Null)
    }
    fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<(), E> {
        Err(self.field_error(format!("`{v}` is not a number")))
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<(), E> {
        Err(self.field_error(format!("`{v:?}` is not a number")))
    }
}

/// A key of an object: the index of the node it names, `None` for a key the layout lacks.
struct Key<'r>(&'r [(String, Node)]);

impl<'de> DeserializeSeed<'de> for Key<'_> {
    type Value = Option<usize>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Option<usize>, D::Error> {
        d.deserialize_str(self)
    }
}

impl<'de> Visitor<'de> for Key<'_> {
    type Value = Option<usize>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a key")
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Option<usize>, E> {
        Ok(self.0.iter().position(|(k, _)| k == v))
    }
}

/// A JSON number (or `null`) as the parser gave it.
#[derive(Clone, Copy)]
pub(super) enum Number {
    U(u64),
    I(i64),
    F(f64),
    Null,
}

impl<'de> serde::Deserialize<'de> for Number {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Number, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Number;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Number, E> {
                Ok(Number::U(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Number, E> {
                Ok(Number::I(v))
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Number, E> {
                Ok(Number::F(v))
            }
            fn visit_unit<E: serde::de::Error>(self) -> Result<Number, E> {
                Ok(Number::Null)
            }
        }
        d.deserialize_any(V)
    }
}

/// Writes `v` as scalar `s` (both JSON readers): integers must be integers in range, floats
/// take any number, `null` is a NaN float.
pub(super) fn put(v: Number, s: Scalar, out: &mut [u8]) -> Result<(), String> {
    fn int<T: TryFrom<i128>>(v: Number) -> Result<T, String> {
        let n: i128 = match v {
            Number::U(u) => u as i128,
            Number::I(i) => i as i128,
            Number::F(f) => return Err(format!("`{f}` is not an integer")),
            Number::Null => return Err("`null` is not an integer".into()),
        };
        T::try_from(n).map_err(|_| format!("{n} is out of range"))
    }
    let float = match v {
        Number::U(u) => u as f64,
        Number::I(i) => i as f64,
        Number::F(f) => f,
        Number::Null => f64::NAN,
    };
    match s {
        Scalar::U8 => out.copy_from_slice(&int::<u8>(v)?.to_ne_bytes()),
        Scalar::I8 => out.copy_from_slice(&int::<i8>(v)?.to_ne_bytes()),
        Scalar::U16 => out.copy_from_slice(&int::<u16>(v)?.to_ne_bytes()),
        Scalar::I16 => out.copy_from_slice(&int::<i16>(v)?.to_ne_bytes()),
        Scalar::U32 => out.copy_from_slice(&int::<u32>(v)?.to_ne_bytes()),
        Scalar::I32 => out.copy_from_slice(&int::<i32>(v)?.to_ne_bytes()),
        Scalar::U64 => out.copy_from_slice(&int::<u64>(v)?.to_ne_bytes()),
        Scalar::I64 => out.copy_from_slice(&int::<i64>(v)?.to_ne_bytes()),
        Scalar::F32 => out.copy_from_slice(&(float as f32).to_ne_bytes()),
        Scalar::F64 => out.copy_from_slice(&float.to_ne_bytes()),
    }
    Ok(())
}
