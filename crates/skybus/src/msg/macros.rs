//! [`message!`](crate::message): one declaration gives a payload type everything the bus needs.

/// Declares a bus message (`#[type_name(…)]` first, then doc comments and the struct): a `#[repr(C)]`, `Copy`, `ZeroCopySend` struct whose first field is the
/// [`Header`](crate::msg::Header), with its versioned iceoryx2 type name, its field layout
/// (`--describe`, `connect.json`, CSV columns), and its validation: `= LIMIT` after a field
/// rejects a non-finite value or one outside ±LIMIT (every element of an array), and an optional
/// `validate(m) { … }` block adds rules of its own (return `Err(Reject::…)`).
///
/// ```
/// skybus::message! {
///     #[type_name("example.YawDamper.v1")]
///     /// Yaw-damper output.
///     pub struct YawDamper {
///         /// Rudder command, rad.
///         pub rudder_rad: f64 = 0.5,
///         pub engaged: u32 = 1.0,
///         pub reserved: u32,
///     }
///     validate(m) {
///         if m.rudder_rad != 0.0 && m.engaged == 0 {
///             return Err(skybus::msg::Reject::Inconsistent { what: "rudder while disengaged" });
///         }
///     }
/// }
/// # use skybus::msg::Message;
/// assert_eq!(YawDamper::TYPE_NAME, "example.YawDamper.v1");
/// ```
#[macro_export]
macro_rules! message {
    (
        #[type_name($tn:literal)]
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[$fmeta:meta])*
                $fvis:vis $field:ident : $ty:ty $(= $limit:expr)?
            ),* $(,)?
        }
        $(validate($m:ident) $body:block)?
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        $vis struct $name {
            /// Sequence number, logical time, origin and flags of the sample.
            pub header: $crate::msg::Header,
            $( $(#[$fmeta])* $fvis $field: $ty, )*
        }

        // SAFETY: `#[repr(C)]`, and every field is a scalar, an array of scalars or the Header
        // (checked below): no pointers, no heap, no Drop.
        unsafe impl $crate::msg::ZeroCopySend for $name {
            unsafe fn type_name() -> &'static str {
                $tn
            }
        }

        const _: () = {
            #[allow(dead_code)]
            fn fields_are_plain_data() {
                fn is_field<T: $crate::msg::Field>() {}
                $( is_field::<$ty>(); )*
            }
        };

        impl $crate::msg::Message for $name {
            const TYPE_NAME: &'static str = $tn;
            const FIELDS: &'static [$crate::msg::FieldLayout] = &[
                $( $crate::msg::FieldLayout {
                    name: stringify!($field),
                    offset: ::core::mem::offset_of!($name, $field),
                    ty: <$ty as $crate::msg::Field>::TYPE,
                }, )*
            ];
            #[inline]
            fn header(&self) -> &$crate::msg::Header {
                &self.header
            }
            #[inline]
            fn header_mut(&mut self) -> &mut $crate::msg::Header {
                &mut self.header
            }
            #[inline]
            fn validate_payload(&self) -> Result<(), $crate::msg::Reject> {
                $( $( $crate::msg::Field::check(&self.$field, stringify!($field), $limit)?; )? )*
                $( let $m = self; $body )?
                Ok(())
            }
            fn write_csv(&self, out: &mut String) {
                $( $crate::msg::Field::write_csv(&self.$field, out); )*
            }
        }
    };
}
