//! Datagram layouts: how a message maps to the bytes a device sends or expects, declared in the
//! deployment so that a device with a fixed wire format is attached without code.
//!
//! * `format = "message"`: the datagram is the message's payload as the bus lays it out (every
//!   field after the header, at its offset minus the header's size, this machine's byte order).
//! * `format = "fields"`: the datagram is a packed list, as FlightGear's generic protocol or
//!   X-Plane's data packets are: `{ field = "bank_rad", type = "f32", scale = 0.0174533 }` puts
//!   a field on the wire as an f32 in the port's `byte_order`, the message value being the wire
//!   value times `scale`; `{ skip = 4 }` is padding; an element of an array field is named
//!   `direction[1]`. Message fields not listed are zero inbound and not sent outbound. `min` and
//!   `max` (message units) bound a field: a datagram outside them is rejected.

use crate::msg::{Header, MessageLayout, Scalar};
use serde::Deserialize;

/// The datagram layout of one gateway port, as declared in `params.ports.<port>`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSpec {
    /// The message type of the port (the catalog reads it too).
    #[serde(rename = "type")]
    pub type_name: String,
    /// Inbound (an output of the task): the local address datagrams arrive at.
    #[serde(default)]
    pub listen: Option<String>,
    /// Outbound (an input of the task): where each new sample is sent.
    #[serde(default)]
    pub send_to: Option<String>,
    /// Inbound: how old the newest datagram may be before consumers hold (the catalog reads it).
    #[serde(default)]
    pub stale_after_ms: Option<f64>,
    /// How the datagram maps to the message (see the module docs).
    pub format: Format,
    /// `"little"` or `"big"`; required with `format = "fields"`.
    #[serde(default)]
    pub byte_order: Option<ByteOrder>,
    /// The datagram's entries in wire order; required with `format = "fields"`, refused with
    /// `format = "message"`.
    #[serde(default)]
    pub fields: Vec<FieldSpec>,
}

/// A port's datagram format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// The datagram is the message's payload as the bus lays it out, this machine's byte order.
    Message,
    /// The datagram is the packed list of [`PortSpec::fields`].
    Fields,
}

/// Byte order of the fields of a `format = "fields"` datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ByteOrder {
    /// Little-endian.
    Little,
    /// Big-endian (network order).
    Big,
}

/// One entry of a `fields` datagram: a field, or `skip` bytes of padding.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSpec {
    /// The message's payload field (`name`, or `name[i]` for an array element).
    #[serde(default)]
    pub field: Option<String>,
    /// Its scalar type on the wire (`"type"`: u8…u64, i8…i64, f32, f64).
    #[serde(rename = "type", default)]
    pub wire_type: Option<String>,
    /// Message value = wire value × scale (finite, non-zero; default 1).
    #[serde(default = "one")]
    pub scale: f64,
    /// Bytes of padding (an entry with no `field` and no `type`).
    #[serde(default)]
    pub skip: usize,
    /// Lower bound of the field, message units.
    #[serde(default)]
    pub min: Option<f64>,
    /// Upper bound of the field, message units.
    #[serde(default)]
    pub max: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// Why a datagram (or a sample to send) was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The datagram is shorter than the layout.
    Short,
    /// The datagram is longer than the layout.
    Long,
    /// A field is NaN or infinite.
    NonFinite,
    /// A field is outside its `min`/`max`, or does not fit its target type.
    OutOfRange,
}

impl Refusal {
    /// Every refusal, in a fixed order.
    pub const ALL: [Refusal; 4] = [
        Refusal::Short,
        Refusal::Long,
        Refusal::NonFinite,
        Refusal::OutOfRange,
    ];

    /// Its snake_case name (`"non_finite"`).
    pub fn name(self) -> &'static str {
        match self {
            Refusal::Short => "short",
            Refusal::Long => "long",
            Refusal::NonFinite => "non_finite",
            Refusal::OutOfRange => "out_of_range",
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Item {
    wire: Scalar,
    wire_offset: usize,
    msg: Scalar,
    msg_offset: usize,
    scale: f64,
    min: f64,
    max: f64,
}

/// A compiled datagram layout for one message layout.
#[derive(Debug, Clone)]
pub struct Wire {
    items: Vec<Item>,
    len: usize,
    big: bool,
    /// Same bytes as the message payload: copied, not converted.
    verbatim: bool,
    msg_size: usize,
}

const HEADER: usize = core::mem::size_of::<Header>();

impl Wire {
    /// Compiles `spec` against the port's message layout; the error names the key.
    pub fn compile(spec: &PortSpec, layout: &MessageLayout) -> Result<Wire, String> {
        match spec.format {
            Format::Message => Self::message(spec, layout),
            Format::Fields => Self::fields(spec, layout),
        }
    }

    /// `format = "message"`: the payload as the bus lays it out, every scalar verbatim.
    fn message(spec: &PortSpec, layout: &MessageLayout) -> Result<Wire, String> {
        if !spec.fields.is_empty() || spec.byte_order.is_some() {
            return Err("`fields` and `byte_order` belong to `format = \"fields\"`; `format = \"message\"` is the payload as the bus lays it out".into());
        }
        let mut items = Vec::new();
        for f in layout
            .fields
            .iter()
            .filter(|f| !f.name.starts_with("header."))
        {
            for i in 0..f.ty.len {
                let off = f.offset + i * f.ty.scalar.size();
                items.push(Item {
                    wire: f.ty.scalar,
                    wire_offset: off - HEADER,
                    msg: f.ty.scalar,
                    msg_offset: off,
                    scale: 1.0,
                    min: f64::NEG_INFINITY,
                    max: f64::INFINITY,
                });
            }
        }
        Ok(Wire {
            items,
            len: layout.size - HEADER,
            big: false,
            verbatim: true,
            msg_size: layout.size,
        })
    }

    /// `format = "fields"`: the device's fields in wire order, each scaled and range-checked.
    fn fields(spec: &PortSpec, layout: &MessageLayout) -> Result<Wire, String> {
        let order = spec.byte_order.ok_or(
            "`byte_order` is missing: say whether the device sends \"little\" or \"big\" endian",
        )?;
        if spec.fields.is_empty() {
            return Err("`fields` is empty: list the datagram's fields in wire order".into());
        }
        let mut items = Vec::new();
        let mut at = 0;
        for (i, f) in spec.fields.iter().enumerate() {
            let key = format!("fields[{i}]");
            match (&f.field, &f.wire_type) {
                (None, None) if f.skip > 0 => at += f.skip,
                (Some(name), Some(ty)) if f.skip == 0 => {
                    let item = Self::field_item(&key, f, name, ty, at, layout)?;
                    if items
                        .iter()
                        .any(|it: &Item| it.msg_offset == item.msg_offset)
                    {
                        return Err(format!("{key}.field: `{name}` is listed twice"));
                    }
                    at += item.wire.size();
                    items.push(item);
                }
                _ => {
                    return Err(format!(
                        "{key}: give either `field` and `type`, or `skip = BYTES`"
                    ))
                }
            }
        }
        Ok(Wire {
            items,
            len: at,
            big: order == ByteOrder::Big,
            verbatim: false,
            msg_size: layout.size,
        })
    }

    /// One `fields[i]` entry, at byte `at` of the datagram.
    fn field_item(
        key: &str,
        f: &FieldSpec,
        name: &str,
        ty: &str,
        at: usize,
        layout: &MessageLayout,
    ) -> Result<Item, String> {
        let wire = Scalar::parse(ty).ok_or_else(|| {
            format!("{key}.type: `{ty}` is not a scalar type (u8…u64, i8…i64, f32, f64)")
        })?;
        let (msg, msg_offset) = element(layout, name).ok_or_else(|| {
            format!(
                "{key}.field: `{name}` is not a payload field of `{}` (an array element is written `name[i]`)",
                layout.type_name
            )
        })?;
        if !(f.scale.is_finite() && f.scale != 0.0) {
            return Err(format!("{key}.scale: must be finite and non-zero"));
        }
        Ok(Item {
            wire,
            wire_offset: at,
            msg,
            msg_offset,
            scale: f.scale,
            min: f.min.unwrap_or(f64::NEG_INFINITY),
            max: f.max.unwrap_or(f64::INFINITY),
        })
    }

    /// Bytes of a datagram.
    pub fn len(&self) -> usize {
        self.len
    }

    /// A datagram of no bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Fills the payload of `msg` (a whole message of the layout; its header is left alone)
    /// from `datagram`, or says why the datagram cannot be flown. No allocation.
    pub fn decode(&self, datagram: &[u8], msg: &mut [u8]) -> Result<(), Refusal> {
        if datagram.len() < self.len {
            return Err(Refusal::Short);
        }
        if datagram.len() > self.len {
            return Err(Refusal::Long);
        }
        debug_assert_eq!(msg.len(), self.msg_size);
        msg[HEADER..].fill(0);
        if self.verbatim {
            msg[HEADER..].copy_from_slice(datagram);
            for it in &self.items {
                let v = it.msg.read(msg, it.msg_offset, false);
                if !v.is_finite() {
                    return Err(Refusal::NonFinite);
                }
            }
            return Ok(());
        }
        for it in &self.items {
            let v = it.wire.read(datagram, it.wire_offset, self.big) * it.scale;
            if !v.is_finite() {
                return Err(Refusal::NonFinite);
            }
            if v < it.min || v > it.max || !put(msg, it.msg_offset, it.msg, false, v) {
                return Err(Refusal::OutOfRange);
            }
        }
        Ok(())
    }

    /// Writes the datagram of `msg` into `out` (at least [`Wire::len`] bytes); returns its length.
    pub fn encode(&self, msg: &[u8], out: &mut [u8]) -> Result<usize, Refusal> {
        let out = &mut out[..self.len];
        if self.verbatim {
            out.copy_from_slice(&msg[HEADER..]);
            return Ok(self.len);
        }
        out.fill(0);
        for it in &self.items {
            let v = it.msg.read(msg, it.msg_offset, false);
            if !v.is_finite() {
                return Err(Refusal::NonFinite);
            }
            if v < it.min
                || v > it.max
                || !put(out, it.wire_offset, it.wire, self.big, v / it.scale)
            {
                return Err(Refusal::OutOfRange);
            }
        }
        Ok(self.len)
    }
}

/// (scalar, byte offset in the message) of a payload field or array element `name[i]`.
fn element(layout: &MessageLayout, name: &str) -> Option<(Scalar, usize)> {
    let (base, index) = match name.split_once('[') {
        None => (name, None),
        Some((b, rest)) => (b, Some(rest.strip_suffix(']')?.parse::<usize>().ok()?)),
    };
    let f = layout
        .fields
        .iter()
        .find(|f| f.name == base && !f.name.starts_with("header."))?;
    match (index, f.ty.array) {
        (None, false) => Some((f.ty.scalar, f.offset)),
        (Some(i), true) if i < f.ty.len => Some((f.ty.scalar, f.offset + i * f.ty.scalar.size())),
        _ => None,
    }
}

/// Stores `v` as scalar `s`; integers are rounded and must fit. False when it does not fit.
fn put(b: &mut [u8], at: usize, s: Scalar, big: bool, v: f64) -> bool {
    let int = |lo: f64, hi: f64| {
        let r = v.round();
        (r >= lo && r <= hi).then_some(r)
    };
    let mut x = [0u8; 8];
    let n = s.size();
    match s {
        Scalar::F64 => x = v.to_ne_bytes(),
        Scalar::F32 => {
            let f = v as f32;
            if !f.is_finite() {
                return false;
            }
            x[..4].copy_from_slice(&f.to_ne_bytes())
        }
        Scalar::U8 => match int(0.0, u8::MAX as f64) {
            Some(r) => x[0] = r as u8,
            None => return false,
        },
        Scalar::I8 => match int(i8::MIN as f64, i8::MAX as f64) {
            Some(r) => x[0] = r as i8 as u8,
            None => return false,
        },
        Scalar::U16 => match int(0.0, u16::MAX as f64) {
            Some(r) => x[..2].copy_from_slice(&(r as u16).to_ne_bytes()),
            None => return false,
        },
        Scalar::I16 => match int(i16::MIN as f64, i16::MAX as f64) {
            Some(r) => x[..2].copy_from_slice(&(r as i16).to_ne_bytes()),
            None => return false,
        },
        Scalar::U32 => match int(0.0, u32::MAX as f64) {
            Some(r) => x[..4].copy_from_slice(&(r as u32).to_ne_bytes()),
            None => return false,
        },
        Scalar::I32 => match int(i32::MIN as f64, i32::MAX as f64) {
            Some(r) => x[..4].copy_from_slice(&(r as i32).to_ne_bytes()),
            None => return false,
        },
        Scalar::U64 => match int(0.0, u64::MAX as f64) {
            Some(r) => x = (r as u64).to_ne_bytes(),
            None => return false,
        },
        Scalar::I64 => match int(i64::MIN as f64, i64::MAX as f64) {
            Some(r) => x = (r as i64).to_ne_bytes(),
            None => return false,
        },
    }
    if big != cfg!(target_endian = "big") {
        x[..n].reverse();
    }
    b[at..at + n].copy_from_slice(&x[..n]);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Message;

    crate::message! {
        #[type_name("test.Attitude.v1")]
        /// An attitude, as a device sends it.
        pub struct AircraftState {
            pub bank_rad: f64 = 3.2,
            pub roll_rate_rad_s: f64 = 6.0,
            pub sim_time_s: f64 = 1.0e9,
        }
    }

    fn spec(toml_text: &str) -> PortSpec {
        toml::from_str(toml_text).unwrap()
    }

    #[test]
    fn a_fields_datagram_round_trips_with_byte_order_and_scale() {
        let layout = AircraftState::layout();
        let s = spec(
            r#"
            type = "skybus.AircraftState.v1"
            format = "fields"
            byte_order = "big"
            fields = [
              { field = "bank_rad", type = "f32", scale = 0.017453292519943295, min = -1.5, max = 1.5 },
              { skip = 2 },
              { field = "sim_time_s", type = "u32", scale = 0.001 },
            ]
            "#,
        );
        let w = Wire::compile(&s, &layout).unwrap();
        assert_eq!(w.len(), 4 + 2 + 4);
        // 30 degrees, big-endian f32; 2 bytes of padding; 1234 ms.
        let mut d = Vec::new();
        d.extend_from_slice(&30.0f32.to_be_bytes());
        d.extend_from_slice(&[0xAA, 0xBB]);
        d.extend_from_slice(&1234u32.to_be_bytes());
        let mut m = vec![0u8; layout.size];
        w.decode(&d, &mut m).unwrap();
        let a: AircraftState = unsafe { std::ptr::read_unaligned(m.as_ptr() as *const _) };
        assert!(
            (a.bank_rad - 30f64.to_radians()).abs() < 1e-7,
            "{}",
            a.bank_rad
        );
        assert!((a.sim_time_s - 1.234).abs() < 1e-12);
        assert_eq!(a.roll_rate_rad_s, 0.0, "unlisted fields are zero");
        // And back: the same bytes (padding as zeros).
        let mut out = [0u8; 64];
        let n = w.encode(&m, &mut out).unwrap();
        assert_eq!(&out[..4], &d[..4]);
        assert_eq!(&out[4..6], &[0, 0]);
        assert_eq!(&out[6..n], &d[6..]);
        // Refusals: short, long, non-finite, out of range.
        assert_eq!(w.decode(&d[..9], &mut m), Err(Refusal::Short));
        assert_eq!(
            w.decode(&[d.clone(), vec![0]].concat(), &mut m),
            Err(Refusal::Long)
        );
        let mut nan = d.clone();
        nan[..4].copy_from_slice(&f32::NAN.to_be_bytes());
        assert_eq!(w.decode(&nan, &mut m), Err(Refusal::NonFinite));
        let mut steep = d.clone();
        steep[..4].copy_from_slice(&100.0f32.to_be_bytes());
        assert_eq!(w.decode(&steep, &mut m), Err(Refusal::OutOfRange));
    }

    #[test]
    fn the_message_format_is_the_payload_and_bad_specs_name_the_key() {
        let layout = AircraftState::layout();
        let w = Wire::compile(&spec("type = \"x\"\nformat = \"message\""), &layout).unwrap();
        assert_eq!(w.len(), layout.size - HEADER);
        for (text, needle) in [
            ("format = \"fields\"\nfields = [{ field = \"bank_rad\", type = \"f32\" }]", "byte_order"),
            ("format = \"fields\"\nbyte_order = \"big\"\nfields = [{ field = \"bank\", type = \"f32\" }]", "fields[0].field"),
            ("format = \"fields\"\nbyte_order = \"big\"\nfields = [{ field = \"bank_rad\", type = \"f16\" }]", "fields[0].type"),
            ("format = \"fields\"\nbyte_order = \"big\"\nfields = [{ field = \"bank_rad\" }]", "fields[0]"),
            ("format = \"message\"\nbyte_order = \"big\"", "belong to"),
        ] {
            let e = Wire::compile(&spec(&format!("type = \"x\"\n{text}")), &layout).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
