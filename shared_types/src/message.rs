//! [`message!`](crate::message!): one definition of a bus struct, from which its field table,
//! layout fingerprint, version, iceoryx2 type name and field walk are generated.

/// Declares a `#[repr(C)]` bus struct and generates from that one definition:
///
/// - the struct itself, `#[repr(C)]`, with its attributes and field doc comments;
/// - `ZeroCopySend`, with the iceoryx2 type name `cinepilot.<Name>.v<version>`;
/// - [`Fields`](crate::fields::Fields): the field table (`FIELDS`: name, type, kind, offset,
///   size), the layout fingerprint (`LAYOUT`), the `VERSION` and the walk `fields()`;
/// - a `const` assertion that the fingerprint is the `layout` the definition states, so that a
///   changed type, order or size of any field does not compile until the layout (and the
///   version) is restated.
///
/// Every field says how the walk treats it after `=>`:
///
/// | kind | the field is | walked as |
/// |---|---|---|
/// | `stamp` | the [`Stamp`](crate::Stamp) | not walked (the envelope) |
/// | `pad` | padding, named `_pad` | not walked |
/// | `value` | a number, `[f64; N]`, `[f32; N]`, `[[f64; 3]; N]` or a nested `message!` struct | one value |
/// | `text` | `[u8; N]`, NUL-padded UTF-8 | a string |
/// | `rows(n)` | a horizon, its first `n` rows valid (`n` a field before it) | `n` rows |
/// | `named(a, b, c)` | a fixed array | one value per element, under these names |
/// | `list(n)` | an array of `message!` structs, `n` of them valid | `n` objects |
/// | `count(items)` | the length of the list `items` | by the list |
/// | `zip(n as beams { enu_m = beam_enu_m, [bx, by] = blocks })` | the first of parallel arrays | `n` objects, each with one entry per array |
/// | `in_list(beams)` | another array of that zip | by the zip |
///
/// ```
/// shared_types::message! {
///     /// A test message.
///     #[derive(Debug, Clone, Copy)]
///     pub struct Probe (version = 3, layout = 0x8204_943b_ef63_ed52) {
///         pub stamp: shared_types::Stamp => stamp,
///         /// [m] a distance.
///         pub range_m: f64 => value,
///         pub flag: u8 => value,
///         pub _pad: [u8; 7] => pad,
///     }
/// }
/// use shared_types::fields::Fields;
/// assert_eq!(Probe::VERSION, 3);
/// assert_eq!(Probe::FIELDS[1].offset, 24);
/// ```
///
/// The same message with `flag` widened to `u32` but the same stated layout does not compile:
///
/// ```compile_fail,E0080
/// shared_types::message! {
///     #[derive(Debug, Clone, Copy)]
///     pub struct Probe (version = 3, layout = 0x8204_943b_ef63_ed52) {
///         pub stamp: shared_types::Stamp => stamp,
///         pub range_m: f64 => value,
///         pub flag: u32 => value,
///         pub _pad: [u8; 4] => pad,
///     }
/// }
/// ```
#[macro_export]
macro_rules! message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident (version = $version:literal, layout = $layout:literal) {
            $(
                $(#[$fmeta:meta])*
                pub $f:ident : $t:ty => $kind:ident $(($($arg:tt)*))?
            ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        pub struct $name {
            $($(#[$fmeta])* pub $f: $t,)*
        }

        // SAFETY: the struct is #[repr(C)] (above) and every field is ZeroCopySend (checked by
        // `__is_zero_copy_send`, as iceoryx2's derive does); the type name carries the version,
        // and the layout assertion below makes a changed layout restate it.
        unsafe impl $crate::__ZeroCopySend for $name {
            fn __is_zero_copy_send(&self) {
                $($crate::__ZeroCopySend::__is_zero_copy_send(&self.$f);)*
            }
            unsafe fn type_name() -> &'static str {
                concat!("cinepilot.", stringify!($name), ".v", $version)
            }
        }

        impl $crate::fields::Fields for $name {
            const FIELDS: &'static [$crate::fields::FieldInfo] = &[$(
                $crate::fields::FieldInfo {
                    name: stringify!($f),
                    ty: stringify!($t),
                    kind: $crate::__field_kind!($kind $(($($arg)*))?),
                    offset: core::mem::offset_of!($name, $f),
                    size: core::mem::size_of::<$t>(),
                },
            )*];
            const LAYOUT: u64 = {
                let h = $crate::fields::layout_start(
                    core::mem::size_of::<$name>(),
                    core::mem::align_of::<$name>(),
                );
                $(let h = $crate::fields::layout_field(
                    h,
                    core::mem::offset_of!($name, $f),
                    core::mem::size_of::<$t>(),
                    <$t as $crate::fields::FieldType>::TAG,
                );)*
                h
            };
            const VERSION: u32 = $version;
            fn fields(&mut self, v: &mut dyn $crate::fields::Visitor) -> $crate::fields::Visit {
                $($crate::__walk_field!(self, v, $f, $kind $(($($arg)*))?);)*
                Ok(())
            }
        }

        impl $crate::fields::FieldType for $name {
            const TAG: u64 = <$name as $crate::fields::Fields>::LAYOUT;
        }

        impl $crate::fields::Walk for $name {
            fn walk(
                &mut self,
                name: &'static str,
                v: &mut dyn $crate::fields::Visitor,
            ) -> $crate::fields::Visit {
                v.object(name, &mut |v| $crate::fields::Fields::fields(self, v))
            }
        }

        // The same comparison as a type: when it fails, the error names the fingerprint the
        // struct has now ("expected an array with a size of <LAYOUT>"), to state as `layout`.
        const _: [(); <$name as $crate::fields::Fields>::LAYOUT as usize] = [(); {
            let stated: u64 = $layout;
            stated as usize
        }];
        const _: () = assert!(
            <$name as $crate::fields::Fields>::LAYOUT == $layout,
            concat!(
                "the layout of ", stringify!($name), " changed: give it a new version and ",
                "state its new layout (shared_types/README.md, 'The version rule')"
            )
        );
    };
}

/// The [`FieldKind`](crate::fields::FieldKind) of a `message!` field kind.
#[doc(hidden)]
#[macro_export]
macro_rules! __field_kind {
    (stamp) => {
        $crate::fields::FieldKind::Stamp
    };
    (pad) => {
        $crate::fields::FieldKind::Padding
    };
    (value) => {
        $crate::fields::FieldKind::Value
    };
    (text) => {
        $crate::fields::FieldKind::Text
    };
    (rows($n:ident)) => {
        $crate::fields::FieldKind::Rows {
            count: stringify!($n),
        }
    };
    (named($($k:ident),*)) => {
        $crate::fields::FieldKind::Named(&[$(stringify!($k)),*])
    };
    (count($list:ident)) => {
        $crate::fields::FieldKind::Count {
            list: stringify!($list),
        }
    };
    (list($n:ident)) => {
        $crate::fields::FieldKind::List {
            count: stringify!($n),
        }
    };
    (zip($n:ident as $list:ident { $($entry:tt = $src:ident),* })) => {
        $crate::fields::FieldKind::Zip {
            count: stringify!($n),
            list: stringify!($list),
        }
    };
    (in_list($list:ident)) => {
        $crate::fields::FieldKind::InList {
            list: stringify!($list),
        }
    };
}

/// The walk of one `message!` field.
#[doc(hidden)]
#[macro_export]
macro_rules! __walk_field {
    ($s:ident, $v:ident, $f:ident, stamp) => {};
    ($s:ident, $v:ident, $f:ident, pad) => {};
    ($s:ident, $v:ident, $f:ident, count($list:ident)) => {
        let _ = &$s.$list;
    };
    ($s:ident, $v:ident, $f:ident, in_list($list:ident)) => {};
    ($s:ident, $v:ident, $f:ident, value) => {
        $crate::fields::Walk::walk(&mut $s.$f, stringify!($f), $v)?;
    };
    ($s:ident, $v:ident, $f:ident, text) => {
        $v.text(stringify!($f), &mut $s.$f)?;
    };
    ($s:ident, $v:ident, $f:ident, rows($n:ident)) => {
        let n = $s.$n;
        $crate::fields::Rows::walk_rows(&mut $s.$f, stringify!($f), n, $v)?;
    };
    ($s:ident, $v:ident, $f:ident, named($($k:ident),*)) => {
        $crate::__walk_item!([$($k),*], &mut $s.$f, $v);
    };
    ($s:ident, $v:ident, $f:ident, list($n:ident)) => {
        let items = &mut $s.$f;
        let capacity = items.len();
        $v.list(stringify!($n), stringify!($f), &mut $s.$n, capacity, &mut |i, v| {
            $crate::fields::Fields::fields(&mut items[i], v)
        })?;
    };
    ($s:ident, $v:ident, $f:ident, zip($n:ident as $list:ident { $($entry:tt = $src:ident),* })) => {
        let ($($src,)*) = ($(&mut $s.$src,)*);
        let capacity = [$($src.len()),*].into_iter().fold(usize::MAX, usize::min);
        $v.list(stringify!($n), stringify!($list), &mut $s.$n, capacity, &mut |i, v| {
            $($crate::__walk_item!($entry, &mut $src[i], v);)*
            Ok(())
        })?;
    };
}

/// One value of a `named` field or a `zip` entry: `[a, b, c]` walks its elements by name.
#[doc(hidden)]
#[macro_export]
macro_rules! __walk_item {
    ([$($k:ident),*], $x:expr, $v:ident) => {
        let [$($k),*] = $x;
        $($crate::fields::Walk::walk($k, stringify!($k), $v)?;)*
    };
    ($name:ident, $x:expr, $v:ident) => {
        $crate::fields::Walk::walk($x, stringify!($name), $v)?;
    };
}
