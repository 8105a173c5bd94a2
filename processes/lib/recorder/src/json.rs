//! Every bus message as one JSON object, and the way back: what `cinepilot echo --json` prints,
//! what the MCAP raw channels hold, what replay reads and what the Foxglove bridge takes from a
//! client.
//!
//! The object is the message's envelope (`topic`, `seq`, `t_origin_ns`, `t_publish_ns`) and its
//! fields under their `shared_types` names, only the valid slots (a trajectory's `n` points, not
//! 128). NaN ("not commanded") is `null`. Numbers round-trip exactly (serde_json writes the
//! shortest text that reads back to the same f64, and parses with `float_roundtrip`).
//!
//! Decoding is for untrusted text: a missing or mistyped field is an error naming its path
//! (`items[2].bbox.w: expected a number`), and the decoded message must pass
//! [`Message::validate`] before anyone publishes it. [`AnyMessage`] is generated from the topic
//! table, and every message's field walk from its one definition (`shared_types::message!`), so
//! a field or a topic cannot be declared and missing here.

use serde_json::{Map, Value};
use shared_types::fields::{FieldError, Fields, Visit, Visitor};
use shared_types::*;

/// Why a JSON text is not a message.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("not JSON: {0}")]
    Syntax(#[from] serde_json::Error),
    #[error("expected a JSON object")]
    NotAnObject,
    #[error("unknown topic '{0}'")]
    UnknownTopic(String),
    #[error("field 'topic': '{found}' where '{expected}' was expected")]
    WrongTopic {
        expected: &'static str,
        found: String,
    },
    #[error("{0}")]
    Field(#[from] FieldError),
    #[error("invalid message: {0}")]
    Invalid(#[from] Invalid),
}

fn field_err(path: &str, name: &str, reason: impl Into<String>) -> FieldError {
    FieldError {
        field: format!("{path}{name}"),
        reason: reason.into(),
    }
}

fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Writes the fields into a JSON map.
#[derive(Default)]
struct Encoder(Map<String, Value>);

impl Encoder {
    fn put(&mut self, name: &str, v: Value) -> Visit {
        self.0.insert(name.to_string(), v);
        Ok(())
    }
}

fn rows_json(rows: &[[f64; 3]], n: u32) -> Value {
    let n = (n as usize).min(rows.len());
    Value::Array(rows[..n].iter().map(|r| Value::from(r.to_vec())).collect())
}

impl Visitor for Encoder {
    fn u64(&mut self, name: &'static str, v: &mut u64) -> Visit {
        self.put(name, Value::from(*v))
    }
    fn u32(&mut self, name: &'static str, v: &mut u32) -> Visit {
        self.put(name, Value::from(*v))
    }
    fn u8(&mut self, name: &'static str, v: &mut u8) -> Visit {
        self.put(name, Value::from(*v))
    }
    fn f64(&mut self, name: &'static str, v: &mut f64) -> Visit {
        self.put(name, Value::from(*v))
    }
    fn f32(&mut self, name: &'static str, v: &mut f32) -> Visit {
        self.put(name, Value::from(*v as f64))
    }
    fn f64s(&mut self, name: &'static str, v: &mut [f64]) -> Visit {
        self.put(name, Value::from(v.to_vec()))
    }
    fn f32s(&mut self, name: &'static str, v: &mut [f32]) -> Visit {
        let wide: Vec<f64> = v.iter().map(|&x| x as f64).collect();
        self.put(name, Value::from(wide))
    }
    fn rows3(&mut self, name: &'static str, rows: &mut [[f64; 3]], n: u32) -> Visit {
        self.put(name, rows_json(rows, n))
    }
    fn rows1(&mut self, name: &'static str, rows: &mut [f64], n: u32) -> Visit {
        let n = (n as usize).min(rows.len());
        self.put(name, Value::from(rows[..n].to_vec()))
    }
    fn text(&mut self, name: &'static str, v: &mut [u8]) -> Visit {
        self.put(name, Value::from(text_of(v)))
    }
    fn object(
        &mut self,
        name: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit {
        let mut e = Encoder::default();
        inner(&mut e)?;
        self.put(name, Value::Object(e.0))
    }
    fn list(
        &mut self,
        count_name: &'static str,
        name: &'static str,
        count: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit {
        let n = (*count as usize).min(capacity);
        let mut items = Vec::with_capacity(n);
        for i in 0..n {
            let mut e = Encoder::default();
            item(i, &mut e)?;
            items.push(Value::Object(e.0));
        }
        self.put(count_name, Value::from(n))?;
        self.put(name, Value::Array(items))
    }
}

/// Reads the fields from a JSON map; `path` prefixes field names in errors (`items[2].`).
struct Decoder<'a> {
    map: &'a Map<String, Value>,
    path: String,
}

impl<'a> Decoder<'a> {
    fn get(&self, name: &str) -> Result<&'a Value, FieldError> {
        self.map
            .get(name)
            .ok_or_else(|| field_err(&self.path, name, "missing"))
    }

    fn whole(&self, name: &str, max: u64) -> Result<u64, FieldError> {
        self.get(name)?
            .as_u64()
            .filter(|v| *v <= max)
            .ok_or_else(|| {
                field_err(
                    &self.path,
                    name,
                    format!("expected a whole number 0..={max}"),
                )
            })
    }

    fn number(&self, name: &str, v: &Value) -> Result<f64, FieldError> {
        match v {
            Value::Null => Ok(f64::NAN),
            Value::Number(x) => x
                .as_f64()
                .ok_or_else(|| field_err(&self.path, name, "expected a number")),
            _ => Err(field_err(&self.path, name, "expected a number or null")),
        }
    }

    fn array(&self, name: &str, len: usize) -> Result<&'a Vec<Value>, FieldError> {
        match self.get(name)? {
            Value::Array(a) if a.len() == len => Ok(a),
            Value::Array(a) => Err(field_err(
                &self.path,
                name,
                format!("expected {len} values, found {}", a.len()),
            )),
            _ => Err(field_err(&self.path, name, "expected an array")),
        }
    }

    fn fill(&self, name: &str, values: &[Value], out: &mut [f64]) -> Visit {
        for (o, v) in out.iter_mut().zip(values) {
            *o = self.number(name, v)?;
        }
        Ok(())
    }

    fn nested(&self, name: &str, v: &'a Value) -> Result<Decoder<'a>, FieldError> {
        match v {
            Value::Object(map) => Ok(Decoder {
                map,
                path: format!("{}{name}.", self.path),
            }),
            _ => Err(field_err(&self.path, name, "expected an object")),
        }
    }

    fn horizon(&self, name: &str, n: u32, capacity: usize) -> Result<&'a Vec<Value>, FieldError> {
        if n as usize > capacity {
            return Err(field_err(
                &self.path,
                name,
                format!("{n} values, more than the {capacity} a message holds"),
            ));
        }
        self.array(name, n as usize)
    }
}

impl Visitor for Decoder<'_> {
    fn u64(&mut self, name: &'static str, v: &mut u64) -> Visit {
        *v = self.whole(name, u64::MAX)?;
        Ok(())
    }
    fn u32(&mut self, name: &'static str, v: &mut u32) -> Visit {
        *v = self.whole(name, u32::MAX as u64)? as u32;
        Ok(())
    }
    fn u8(&mut self, name: &'static str, v: &mut u8) -> Visit {
        *v = self.whole(name, u8::MAX as u64)? as u8;
        Ok(())
    }
    fn f64(&mut self, name: &'static str, v: &mut f64) -> Visit {
        *v = self.number(name, self.get(name)?)?;
        Ok(())
    }
    fn f32(&mut self, name: &'static str, v: &mut f32) -> Visit {
        *v = self.number(name, self.get(name)?)? as f32;
        Ok(())
    }
    fn f64s(&mut self, name: &'static str, v: &mut [f64]) -> Visit {
        let a = self.array(name, v.len())?;
        self.fill(name, a, v)
    }
    fn f32s(&mut self, name: &'static str, v: &mut [f32]) -> Visit {
        let a = self.array(name, v.len())?;
        for (o, x) in v.iter_mut().zip(a) {
            *o = self.number(name, x)? as f32;
        }
        Ok(())
    }
    fn rows3(&mut self, name: &'static str, rows: &mut [[f64; 3]], n: u32) -> Visit {
        let a = self.horizon(name, n, rows.len())?;
        for (i, (row, v)) in rows.iter_mut().zip(a).enumerate() {
            let inner = self.nested_row(name, i);
            match v {
                Value::Array(xs) if xs.len() == 3 => inner.fill("", xs, row)?,
                _ => return Err(field_err(&inner.path, "", "expected 3 numbers")),
            }
        }
        Ok(())
    }
    fn rows1(&mut self, name: &'static str, rows: &mut [f64], n: u32) -> Visit {
        let a = self.horizon(name, n, rows.len())?;
        self.fill(name, a, rows)
    }
    fn text(&mut self, name: &'static str, v: &mut [u8]) -> Visit {
        let s = self
            .get(name)?
            .as_str()
            .ok_or_else(|| field_err(&self.path, name, "expected a string"))?;
        if s.len() > v.len() || s.contains('\0') {
            return Err(field_err(
                &self.path,
                name,
                format!("expected at most {} bytes without NUL", v.len()),
            ));
        }
        v.fill(0);
        v[..s.len()].copy_from_slice(s.as_bytes());
        Ok(())
    }
    fn object(
        &mut self,
        name: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit {
        let mut d = self.nested(name, self.get(name)?)?;
        inner(&mut d)
    }
    fn list(
        &mut self,
        count_name: &'static str,
        name: &'static str,
        count: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit {
        let n = self.whole(count_name, capacity as u64)? as u32;
        let a = self.array(name, n as usize)?;
        for (i, v) in a.iter().enumerate() {
            let mut d = self.nested(&format!("{name}[{i}]"), v)?;
            item(i, &mut d)?;
        }
        *count = n;
        Ok(())
    }
}

impl Decoder<'_> {
    fn nested_row(&self, name: &str, i: usize) -> Decoder<'_> {
        Decoder {
            map: self.map,
            path: format!("{}{name}[{i}]", self.path),
        }
    }
}

/// Writes a JSON schema (draft 2020-12) of the fields.
#[derive(Default)]
struct Schema {
    properties: Map<String, Value>,
    required: Vec<Value>,
}

impl Schema {
    fn put(&mut self, name: &str, v: Value) -> Visit {
        self.properties.insert(name.to_string(), v);
        self.required.push(Value::from(name));
        Ok(())
    }
    fn object(self) -> Value {
        serde_json::json!({"type": "object", "properties": self.properties, "required": self.required})
    }
}

fn number_schema() -> Value {
    serde_json::json!({"type": ["number", "null"]})
}

fn vector_schema(len: usize) -> Value {
    serde_json::json!({"type": "array", "items": number_schema(), "minItems": len, "maxItems": len})
}

fn whole_schema(max: u64) -> Value {
    serde_json::json!({"type": "integer", "minimum": 0, "maximum": max})
}

impl Visitor for Schema {
    fn u64(&mut self, name: &'static str, _: &mut u64) -> Visit {
        self.put(name, whole_schema(u64::MAX))
    }
    fn u32(&mut self, name: &'static str, _: &mut u32) -> Visit {
        self.put(name, whole_schema(u32::MAX as u64))
    }
    fn u8(&mut self, name: &'static str, _: &mut u8) -> Visit {
        self.put(name, whole_schema(u8::MAX as u64))
    }
    fn f64(&mut self, name: &'static str, _: &mut f64) -> Visit {
        self.put(name, number_schema())
    }
    fn f32(&mut self, name: &'static str, _: &mut f32) -> Visit {
        self.put(name, number_schema())
    }
    fn f64s(&mut self, name: &'static str, v: &mut [f64]) -> Visit {
        self.put(name, vector_schema(v.len()))
    }
    fn f32s(&mut self, name: &'static str, v: &mut [f32]) -> Visit {
        self.put(name, vector_schema(v.len()))
    }
    fn rows3(&mut self, name: &'static str, rows: &mut [[f64; 3]], _: u32) -> Visit {
        let s =
            serde_json::json!({"type": "array", "items": vector_schema(3), "maxItems": rows.len()});
        self.put(name, s)
    }
    fn rows1(&mut self, name: &'static str, rows: &mut [f64], _: u32) -> Visit {
        let s =
            serde_json::json!({"type": "array", "items": number_schema(), "maxItems": rows.len()});
        self.put(name, s)
    }
    fn text(&mut self, name: &'static str, v: &mut [u8]) -> Visit {
        self.put(
            name,
            serde_json::json!({"type": "string", "maxLength": v.len()}),
        )
    }
    fn object(
        &mut self,
        name: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit {
        let mut s = Schema::default();
        inner(&mut s)?;
        self.put(name, s.object())
    }
    fn list(
        &mut self,
        count_name: &'static str,
        name: &'static str,
        _: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit {
        let mut s = Schema::default();
        item(0, &mut s)?;
        self.put(count_name, whole_schema(capacity as u64))?;
        let items = serde_json::json!({"type": "array", "items": s.object(), "maxItems": capacity});
        self.put(name, items)
    }
}

/// Moves every absolute time (`*_ns` fields other than zero, which means "none") by `dt_ns`.
struct Shift(i64);

impl Visitor for Shift {
    fn u64(&mut self, name: &'static str, v: &mut u64) -> Visit {
        if name.ends_with("_ns") && *v != 0 {
            *v = v.saturating_add_signed(self.0);
        }
        Ok(())
    }
    fn u32(&mut self, _: &'static str, _: &mut u32) -> Visit {
        Ok(())
    }
    fn u8(&mut self, _: &'static str, _: &mut u8) -> Visit {
        Ok(())
    }
    fn f64(&mut self, _: &'static str, _: &mut f64) -> Visit {
        Ok(())
    }
    fn f32(&mut self, _: &'static str, _: &mut f32) -> Visit {
        Ok(())
    }
    fn f64s(&mut self, _: &'static str, _: &mut [f64]) -> Visit {
        Ok(())
    }
    fn f32s(&mut self, _: &'static str, _: &mut [f32]) -> Visit {
        Ok(())
    }
    fn rows3(&mut self, _: &'static str, _: &mut [[f64; 3]], _: u32) -> Visit {
        Ok(())
    }
    fn rows1(&mut self, _: &'static str, _: &mut [f64], _: u32) -> Visit {
        Ok(())
    }
    fn text(&mut self, _: &'static str, _: &mut [u8]) -> Visit {
        Ok(())
    }
    fn object(
        &mut self,
        _: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit {
        inner(self)
    }
    fn list(
        &mut self,
        _: &'static str,
        _: &'static str,
        count: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit {
        for i in 0..(*count as usize).min(capacity) {
            item(i, self)?;
        }
        Ok(())
    }
}

/// The JSON object of a message: its envelope and its fields.
pub fn encode<T: Fields + Copy>(topic: &str, stamp: &Stamp, msg: &T) -> Value {
    let mut e = Encoder::default();
    e.0.insert("topic".into(), Value::from(topic));
    e.0.insert("seq".into(), Value::from(stamp.seq));
    e.0.insert("t_origin_ns".into(), Value::from(stamp.t_origin_ns));
    e.0.insert("t_publish_ns".into(), Value::from(stamp.t_publish_ns));
    let mut copy = *msg;
    // Encoding reads every field and cannot fail.
    let _ = copy.fields(&mut e);
    Value::Object(e.0)
}

/// The message a JSON object describes, validated. `topic`, `seq`, `t_origin_ns` and
/// `t_publish_ns` may be left out (a client's request has none; a publisher stamps anew).
pub fn decode<T: Message + Fields>(v: &Value) -> Result<T, DecodeError> {
    let map = object_of(v)?;
    if let Some(t) = map.get("topic") {
        if t.as_str() != Some(T::TOPIC.name) {
            return Err(DecodeError::WrongTopic {
                expected: T::TOPIC.name,
                found: t.to_string(),
            });
        }
    }
    let d = Decoder {
        map,
        path: String::new(),
    };
    let mut msg = T::zeroed();
    let s = msg.stamp_mut();
    for (name, slot) in [
        ("seq", &mut s.seq),
        ("t_origin_ns", &mut s.t_origin_ns),
        ("t_publish_ns", &mut s.t_publish_ns),
    ] {
        if map.contains_key(name) {
            *slot = d.whole(name, u64::MAX)?;
        }
    }
    decode_fields(v, &mut msg)?;
    msg.validate()?;
    Ok(msg)
}

fn object_of(v: &Value) -> Result<&Map<String, Value>, DecodeError> {
    match v {
        Value::Object(map) => Ok(map),
        _ => Err(DecodeError::NotAnObject),
    }
}

/// Reads every field but the stamp from a JSON object into `msg`, without validating it.
pub(crate) fn decode_fields<T: Fields>(v: &Value, msg: &mut T) -> Result<(), DecodeError> {
    let mut d = Decoder {
        map: object_of(v)?,
        path: String::new(),
    };
    msg.fields(&mut d)?;
    Ok(())
}

/// The JSON schema of a topic's objects.
pub fn schema<T: Fields + Copy>(topic: &str, msg: &T) -> Value {
    let mut s = Schema::default();
    s.put("topic", serde_json::json!({"const": topic})).ok();
    for name in ["seq", "t_origin_ns", "t_publish_ns"] {
        s.put(name, whole_schema(u64::MAX)).ok();
    }
    let mut copy = *msg;
    let _ = copy.fields(&mut s);
    let mut v = s.object();
    v["title"] = Value::from(format!("cinepilot {topic}"));
    v["$schema"] = Value::from("https://json-schema.org/draft/2020-12/schema");
    v
}

/// Moves every absolute time of `msg` (its stamp and its `*_ns` fields) by `dt_ns`.
pub fn shift_times<T: Message + Fields>(msg: &mut T, dt_ns: i64) {
    let s = msg.stamp_mut();
    s.t_origin_ns = s.t_origin_ns.saturating_add_signed(dt_ns);
    s.t_publish_ns = s.t_publish_ns.saturating_add_signed(dt_ns);
    let _ = msg.fields(&mut Shift(dt_ns));
}

/// Generates [`AnyMessage`] from the topic table: one variant per message topic (every row but
/// frames and depth frames, whose pixels are not a JSON message).
macro_rules! any_message {
    (FRAMES: frames, FrameHeader, $($fx:expr),*; $fdoc:literal;
     DEPTH_FRAMES: depth_frames, DepthFrameHeader, $($dx:expr),*; $ddoc:literal;
     $($c:ident: $name:ident, $ty:ident, $($x:expr),*; $doc:literal;)*) => {
        /// A message of any topic but frames and depth frames.
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnyMessage {
            $($ty(Box<$ty>),)*
        }

        /// Every topic that has a JSON form (all but frames and depth frames), in the table's
        /// order.
        pub const MESSAGE_TOPICS: &[&str] = &[$(stringify!($name)),*];

        impl AnyMessage {
            pub fn topic(&self) -> &'static str {
                match self {
                    $(Self::$ty(_) => stringify!($name),)*
                }
            }

            pub fn stamp(&self) -> Stamp {
                match self {
                    $(Self::$ty(m) => *m.stamp(),)*
                }
            }

            pub fn to_json(&self) -> Value {
                match self {
                    $(Self::$ty(m) => encode(stringify!($name), m.stamp(), &**m),)*
                }
            }

            /// Decodes (and validates) a message of `topic`.
            pub fn from_json(topic: &str, v: &Value) -> Result<Self, DecodeError> {
                match topic {
                    $(stringify!($name) => Ok(Self::$ty(Box::new(decode::<$ty>(v)?))),)*
                    other => Err(DecodeError::UnknownTopic(other.to_string())),
                }
            }

            /// The message in Rust's debug notation (the inner struct, as `cinepilot echo`
            /// has always printed it).
            pub fn debug_text(&self) -> String {
                match self {
                    $(Self::$ty(m) => format!("{:?}", **m),)*
                }
            }

            /// Moves every absolute time by `dt_ns` (replay onto today's clock).
            pub fn shift_times(&mut self, dt_ns: i64) {
                match self {
                    $(Self::$ty(m) => shift_times(&mut **m, dt_ns),)*
                }
            }
        }

        /// The JSON schema of `topic`'s objects (None for frames, depth frames and unknown names).
        pub fn schema_of(topic: &str) -> Option<Value> {
            match topic {
                $(stringify!($name) => Some(schema(topic, &<$ty as Message>::zeroed())),)*
                _ => None,
            }
        }
    };
}

shared_types::for_each_topic!(any_message);

/// A frame header's JSON (its envelope and geometry; the pixels are not text).
pub fn frame_header_json(h: &FrameHeader) -> Value {
    encode("frames", &h.stamp, h)
}

/// A depth frame header's JSON (its envelope, geometry, intrinsics and mount; the depth is not
/// text).
pub fn depth_frame_header_json(h: &DepthFrameHeader) -> Value {
    encode("depth_frames", &h.stamp, h)
}

#[cfg(test)]
#[path = "json_tests.rs"]
mod tests;
