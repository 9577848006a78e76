//! Message types: `#[repr(C)]`, `Copy`, [`ZeroCopySend`] payloads that all start with one [`Header`].
//!
//! Every payload has an explicit, versioned `#[type_name]` so that two processes built from
//! different crates still agree on the type (iceoryx2 compares type names, and the default name is
//! the Rust path). Bump the version suffix whenever a field changes.
//!
//! Every payload implements [`Message::validate`]: the bus calls it on every received sample, and
//! before sending, so that a NaN or an out-of-range value is rejected and counted, never flown.

mod json;
mod json_reader;
mod layout;
#[macro_use]
mod macros;

pub use iceoryx2::prelude::ZeroCopySend;
pub use json::{JsonText, LAYOUT_KEYWORD};
pub use json_reader::JsonReader;
pub use layout::{Field, FieldLayout, FieldType, LayoutField, MessageLayout, Scalar};

use core::fmt;

/// Validity bits of [`Header::flags`].
pub mod flags {
    /// The payload is a normal, valid output of its producer.
    pub const VALID: u32 = 1 << 0;
    /// The producer's inputs were stale; this is its last safe output held.
    pub const HOLD: u32 = 1 << 1;
    /// An initial value published before the first release (e.g. a plant's initial state).
    pub const INITIAL: u32 = 1 << 2;
    /// A command from a consumer in its degraded mode (the roll autopilot disengaged and
    /// rolling wings level): to be flown, and to be told to the crew.
    pub const DISENGAGED: u32 = 1 << 3;
    /// All bits a producer may set; anything else makes the header insane.
    pub const KNOWN: u32 = VALID | HOLD | INITIAL | DISENGAGED;
}

/// The header every payload starts with.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("skybus.Header.v1")]
pub struct Header {
    /// Per-publisher sequence number, starting at 0 (gaps = drops; a reset = publisher restart).
    pub seq: u64,
    /// Logical time (ns since the deployment epoch) from which this sample is valid: the
    /// producer's release time plus its logical execution time (LET = deadline).
    pub logical_ns: u64,
    /// CLOCK_MONOTONIC time of the oldest sensor sample this value derives from.
    pub origin_ns: u64,
    /// CLOCK_MONOTONIC time at which the sample was sent.
    pub publish_ns: u64,
    /// Validity bits, see [`flags`].
    pub flags: u32,
    /// Explicit padding so the layout has no implicit holes.
    pub reserved: u32,
}

impl Header {
    /// The header's own fields, for [`MessageLayout`].
    pub const FIELDS: &'static [FieldLayout] = &[
        Self::field("seq", core::mem::offset_of!(Header, seq), Scalar::U64),
        Self::field(
            "logical_ns",
            core::mem::offset_of!(Header, logical_ns),
            Scalar::U64,
        ),
        Self::field(
            "origin_ns",
            core::mem::offset_of!(Header, origin_ns),
            Scalar::U64,
        ),
        Self::field(
            "publish_ns",
            core::mem::offset_of!(Header, publish_ns),
            Scalar::U64,
        ),
        Self::field("flags", core::mem::offset_of!(Header, flags), Scalar::U32),
        Self::field(
            "reserved",
            core::mem::offset_of!(Header, reserved),
            Scalar::U32,
        ),
    ];

    const fn field(name: &'static str, offset: usize, scalar: Scalar) -> FieldLayout {
        FieldLayout {
            name,
            offset,
            ty: FieldType {
                scalar,
                len: 1,
                array: false,
            },
        }
    }
}

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reject {
    /// A field is NaN or infinite.
    NonFinite {
        /// The field's name.
        field: &'static str,
    },
    /// A field is finite but outside its physical range.
    OutOfRange {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The largest magnitude allowed.
        limit: f64,
    },
    /// The header's flags have unknown bits or lack [`flags::VALID`].
    BadFlags {
        /// The header's flags.
        flags: u32,
    },
    /// The sample claims to derive from a sensor reading after it was sent.
    OriginAfterPublish {
        /// The header's `origin_ns`.
        origin_ns: u64,
        /// The header's `publish_ns`.
        publish_ns: u64,
    },
    /// The logical time went backwards on this topic (duplicate or replayed sample).
    LogicalTimeBackwards {
        /// Logical time of the previous accepted sample, ns.
        previous_ns: u64,
        /// Logical time of this one, ns.
        logical_ns: u64,
    },
    /// A domain-specific consistency rule was violated.
    Inconsistent {
        /// The rule, in words.
        what: &'static str,
    },
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reject::NonFinite { field } => write!(f, "field `{field}` is not finite"),
            Reject::OutOfRange {
                field,
                value,
                limit,
            } => {
                write!(f, "field `{field}` = {value} is outside ±{limit}")
            }
            Reject::BadFlags { flags } => write!(f, "header flags {flags:#x} are not valid"),
            Reject::OriginAfterPublish {
                origin_ns,
                publish_ns,
            } => {
                write!(f, "origin {origin_ns} ns is after publish {publish_ns} ns")
            }
            Reject::LogicalTimeBackwards {
                previous_ns,
                logical_ns,
            } => {
                write!(
                    f,
                    "logical time {logical_ns} ns is not after {previous_ns} ns"
                )
            }
            Reject::Inconsistent { what } => write!(f, "inconsistent: {what}"),
        }
    }
}

/// Checks that `value` is finite and |value| ≤ `limit`.
#[inline]
pub fn check_range(field: &'static str, value: f64, limit: f64) -> Result<(), Reject> {
    if !value.is_finite() {
        return Err(Reject::NonFinite { field });
    }
    if value.abs() > limit {
        return Err(Reject::OutOfRange {
            field,
            value,
            limit,
        });
    }
    Ok(())
}

/// A payload that can travel on the bus. Declare one with [`message!`](crate::message), which
/// writes this impl, the iceoryx2 type name and the field layout from one struct declaration.
pub trait Message: Copy + Default + fmt::Debug + ZeroCopySend + Send + 'static {
    /// The versioned iceoryx2 type name (`crate.Type.vN`): what two crates must agree on.
    const TYPE_NAME: &'static str;
    /// The payload fields after the header, in declaration order, with their offsets.
    const FIELDS: &'static [FieldLayout];
    /// The message's header.
    fn header(&self) -> &Header;
    /// The message's header, to stamp.
    fn header_mut(&mut self) -> &mut Header;
    /// Physical validity of the payload fields (the header is checked by the bus).
    fn validate_payload(&self) -> Result<(), Reject>;
    /// Writes the payload fields (not the header) as CSV cells, one per scalar, in
    /// [`MessageLayout::csv_columns`] order. f64 is printed in Rust's shortest round-trip form,
    /// so equal text means equal bits.
    fn write_csv(&self, out: &mut String);

    /// The full layout (header included), for `--describe`, `connect.json` and tools.
    fn layout() -> MessageLayout {
        MessageLayout::of::<Self>()
    }

    /// Header sanity plus payload validity.
    fn validate(&self) -> Result<(), Reject> {
        validate_header(self.header())?;
        self.validate_payload()
    }
}

/// Header sanity: known flags, VALID set, and no origin after the publish time.
pub fn validate_header(h: &Header) -> Result<(), Reject> {
    if h.flags & !flags::KNOWN != 0 || h.flags & flags::VALID == 0 {
        return Err(Reject::BadFlags { flags: h.flags });
    }
    if h.origin_ns > h.publish_ns {
        return Err(Reject::OriginAfterPublish {
            origin_ns: h.origin_ns,
            publish_ns: h.publish_ns,
        });
    }
    Ok(())
}
