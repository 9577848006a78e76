//! A message as JSON, from its layout alone: the JSON Schema of a layout and the JSON text of
//! one message's bytes. This is what MCAP tools and Foxglove decode (`jsonschema` schemas,
//! `json` messages). Dotted field names nest (`header.seq` → `{"header": {"seq": …}}`), arrays are
//! JSON arrays, and numbers are written in shortest round-trip form, so the JSON gives back the
//! exact bits (f32 fields too: the nearest f32 to the printed decimal is the original).

use super::{MessageLayout, Scalar};
use serde_json::{json, Map, Value};

/// Key under which the schema carries the layout itself (JSON Schema ignores unknown keywords),
/// so a reader can rebuild the C struct — replay does.
pub const LAYOUT_KEYWORD: &str = "skybus_layout";

impl MessageLayout {
    /// The JSON Schema (draft 2020-12) of this layout's JSON messages.
    pub fn json_schema(&self) -> Value {
        let mut root = Map::new();
        for f in &self.fields {
            let leaf = match (f.ty.array, f.ty.scalar) {
                (false, s) => scalar_schema(s),
                (true, s) => json!({
                    "type": "array",
                    "items": scalar_schema(s),
                    "minItems": f.ty.len,
                    "maxItems": f.ty.len,
                }),
            };
            insert(&mut root, &f.name, leaf);
        }
        let mut schema = object_schema(root);
        let o = schema.as_object_mut().expect("an object");
        o.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        o.insert("title".into(), json!(self.type_name));
        o.insert(
            LAYOUT_KEYWORD.into(),
            serde_json::to_value(self).expect("a layout serialises"),
        );
        schema
    }

    /// Appends one message's bytes as JSON text (non-finite floats as `null`).
    pub fn write_json(&self, bytes: &[u8], out: &mut String) {
        self.json_text().write(bytes, out);
    }

    /// The JSON text of this layout's messages with the values left out, for writing many
    /// messages of one layout ([`JsonText::write`]) without walking the layout each time.
    pub fn json_text(&self) -> JsonText {
        let mut segments = vec![];
        let mut text = String::new();
        let mut slot = |text: &mut String, offset: usize, scalar: Scalar| {
            segments.push((std::mem::take(text), offset, scalar));
        };
        text.push('{');
        let mut open: Option<&str> = None;
        let mut first = true;
        for f in &self.fields {
            let (group, leaf) = match f.name.split_once('.') {
                Some((g, l)) => (Some(g), l),
                None => (None, f.name.as_str()),
            };
            if open != group {
                if open.is_some() {
                    text.push('}');
                    first = false;
                }
                if let Some(g) = group {
                    if !first {
                        text.push(',');
                    }
                    push_key(&mut text, g);
                    text.push('{');
                    first = true;
                }
                open = group;
            }
            if !first {
                text.push(',');
            }
            first = false;
            push_key(&mut text, leaf);
            if f.ty.array {
                text.push('[');
            }
            for i in 0..f.ty.len {
                if i > 0 {
                    text.push(',');
                }
                slot(&mut text, f.offset + i * f.ty.scalar.size(), f.ty.scalar);
            }
            if f.ty.array {
                text.push(']');
            }
        }
        if open.is_some() {
            text.push('}');
        }
        text.push('}');
        JsonText {
            segments,
            tail: text,
        }
    }
}

/// A layout's JSON message text between its values: each value follows its segment's text.
#[derive(Debug, Clone)]
pub struct JsonText {
    segments: Vec<(String, usize, Scalar)>,
    tail: String,
}

impl JsonText {
    /// Appends one message's bytes as JSON text (non-finite floats as `null`).
    pub fn write(&self, bytes: &[u8], out: &mut String) {
        for (text, offset, scalar) in &self.segments {
            out.push_str(text);
            push_value(bytes, *offset, *scalar, out);
        }
        out.push_str(&self.tail);
    }
}

impl MessageLayout {
    /// The inverse of [`MessageLayout::write_json`]: fills `out` (a whole message of this layout,
    /// zeroed first) from one JSON message. Every field must be present, with the right type
    /// and in range of its scalar type; numbers parse exactly (shortest round-trip text gives
    /// back the bits).
    pub fn bytes_from_json(&self, msg: &Value, out: &mut [u8]) -> Result<(), String> {
        super::json_reader::check_len(&self.type_name, self.size, out)?;
        for f in &self.fields {
            let mut v = msg;
            for part in f.name.split('.') {
                v = v.get(part).ok_or_else(|| {
                    format!("`{}`: field `{}` is missing", self.type_name, f.name)
                })?;
            }
            let values: Vec<&Value> = if f.ty.array {
                let a = v
                    .as_array()
                    .filter(|a| a.len() == f.ty.len)
                    .ok_or_else(|| {
                        format!(
                            "`{}`: field `{}` is not an array of {}",
                            self.type_name, f.name, f.ty.len
                        )
                    })?;
                a.iter().collect()
            } else {
                vec![v]
            };
            for (i, v) in values.into_iter().enumerate() {
                let at = f.offset + i * f.ty.scalar.size();
                put_json(v, f.ty.scalar, &mut out[at..at + f.ty.scalar.size()])
                    .map_err(|why| format!("`{}`: field `{}`: {why}", self.type_name, f.name))?;
            }
        }
        Ok(())
    }
}

fn put_json(v: &Value, s: Scalar, out: &mut [u8]) -> Result<(), String> {
    use super::json_reader::Number;
    let n = if v.is_null() {
        Number::Null
    } else if let Some(u) = v.as_u64() {
        Number::U(u)
    } else if let Some(i) = v.as_i64() {
        Number::I(i)
    } else if let Some(f) = v.as_f64() {
        Number::F(f)
    } else {
        return Err(format!("`{v}` is not a number"));
    };
    super::json_reader::put(n, s, out)
}

fn scalar_schema(s: Scalar) -> Value {
    match s {
        Scalar::F32 | Scalar::F64 => json!({"type": "number"}),
        _ => json!({"type": "integer"}),
    }
}

fn object_schema(properties: Map<String, Value>) -> Value {
    let required: Vec<&String> = properties.keys().collect();
    json!({"type": "object", "properties": properties, "required": required})
}

/// Inserts `leaf` under a dotted `name`, making the intermediate object schemas.
fn insert(root: &mut Map<String, Value>, name: &str, leaf: Value) {
    match name.split_once('.') {
        None => {
            root.insert(name.to_string(), leaf);
        }
        Some((head, rest)) => {
            let entry = root
                .entry(head.to_string())
                .or_insert_with(|| object_schema(Map::new()));
            let props = entry["properties"]
                .as_object_mut()
                .expect("an object schema");
            insert(props, rest, leaf);
            let required: Vec<Value> = props.keys().map(|k| json!(k)).collect();
            entry["required"] = Value::Array(required);
        }
    }
}

fn push_key(out: &mut String, key: &str) {
    // Field names are Rust identifiers: no character needs escaping.
    out.push('"');
    out.push_str(key);
    out.push_str("\":");
}

/// A value as JSON: floats `null` when not finite, and always with a fraction or an exponent,
/// so that readers take them as floats (`-0` would read back as the integer 0 and lose its sign).
fn push_value(bytes: &[u8], offset: usize, s: Scalar, out: &mut String) {
    let finite = match s {
        Scalar::F32 => {
            f32::from_ne_bytes(bytes[offset..offset + 4].try_into().unwrap()).is_finite()
        }
        Scalar::F64 => {
            f64::from_ne_bytes(bytes[offset..offset + 8].try_into().unwrap()).is_finite()
        }
        _ => true,
    };
    if finite {
        super::layout::push_scalar(bytes, offset, s, out);
    } else {
        out.push_str("null");
    }
}

#[cfg(test)]
mod tests {
    use crate::msg::Message;

    crate::message! {
        #[type_name("test.Direction.v1")]
        /// A payload with arrays, as JSON nests them.
        pub struct SunEstimate {
            pub direction: [f64; 3] = 2.0,
            pub covariance: [f64; 9] = 1.0,
            pub used_mask: u64,
        }
    }

    #[test]
    fn json_nests_the_header_and_gives_back_the_bits() {
        let mut m = SunEstimate::default();
        m.header.seq = u64::MAX;
        m.header.flags = 1;
        m.direction = [0.1 + 0.2, -0.0, 1e-300];
        let layout = SunEstimate::layout();
        // SAFETY: plain old data.
        let bytes = unsafe {
            core::slice::from_raw_parts(
                &m as *const SunEstimate as *const u8,
                core::mem::size_of::<SunEstimate>(),
            )
        };
        let mut text = String::new();
        layout.write_json(bytes, &mut text);
        let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        assert_eq!(v["header"]["seq"].as_u64(), Some(u64::MAX));
        assert_eq!(v["header"]["flags"], 1);
        let d: Vec<f64> = v["direction"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(d[0].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(d[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(d[2], 1e-300);
        // Every field of the layout is in the schema, and the schema carries the layout.
        let s = layout.json_schema();
        assert_eq!(s["title"], SunEstimate::TYPE_NAME);
        assert_eq!(
            s["properties"]["header"]["properties"]["seq"]["type"],
            "integer"
        );
        assert_eq!(s["properties"]["direction"]["maxItems"], 3);
        let back: crate::msg::MessageLayout =
            serde_json::from_value(s[super::LAYOUT_KEYWORD].clone()).unwrap();
        assert_eq!(back, layout);
        // And the JSON gives back the very bytes.
        let mut again = vec![0u8; layout.size];
        layout.bytes_from_json(&v, &mut again).unwrap();
        assert_eq!(again, bytes);
        let mut missing = v.clone();
        missing["header"].as_object_mut().unwrap().remove("seq");
        let e = layout.bytes_from_json(&missing, &mut again).unwrap_err();
        assert!(e.contains("header.seq"), "{e}");
        // The reader that walks the text gives back the same bytes, and refuses what
        // `bytes_from_json` refuses, naming the field.
        let reader = layout.json_reader();
        let mut walked = vec![0xAAu8; layout.size];
        reader.read(text.as_bytes(), &mut walked).unwrap();
        assert_eq!(walked, bytes);
        let e = reader
            .read(missing.to_string().as_bytes(), &mut walked)
            .unwrap_err();
        assert!(e.contains("header.seq") && e.contains("missing"), "{e}");
        let mut extra = v.clone();
        extra["note"] = serde_json::json!({"any": [1, "thing"]});
        reader
            .read(extra.to_string().as_bytes(), &mut walked)
            .unwrap();
        assert_eq!(walked, bytes, "a key the layout lacks is ignored");
        for (bad, why) in [
            (serde_json::json!(-1), "out of range"),
            (serde_json::json!(1.5), "not an integer"),
            (serde_json::json!("7"), "not a number"),
        ] {
            let mut b = v.clone();
            b["used_mask"] = bad.clone();
            assert!(layout.bytes_from_json(&b, &mut again).is_err(), "{bad}");
            let e = reader
                .read(b.to_string().as_bytes(), &mut walked)
                .unwrap_err();
            assert!(e.contains("used_mask") && e.contains(why), "{bad}: {e}");
        }
        let mut short = v.clone();
        short["direction"] = serde_json::json!([1.0, 2.0]);
        assert!(layout.bytes_from_json(&short, &mut again).is_err());
        let e = reader
            .read(short.to_string().as_bytes(), &mut walked)
            .unwrap_err();
        assert!(e.contains("direction"), "{e}");
        let mut nan = v.clone();
        nan["direction"] = serde_json::json!([null, 0.0, 0.0]);
        reader
            .read(nan.to_string().as_bytes(), &mut walked)
            .unwrap();
        layout.bytes_from_json(&nan, &mut again).unwrap();
        assert_eq!(walked, again, "null is a NaN float in both");
        assert!(reader.read(b"{\"header\":", &mut walked).is_err());
    }
}
