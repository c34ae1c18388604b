//! A channel as a table of fields: the value an accessor returns, the field and the channel
//! types, and from the one table the JSON encoding of a message (allocation-free once the
//! buffer has grown), its JSON Schema and its flattened field paths.

use ipc_types::Header;
use std::io::Write;

/// One field's value as the encoder writes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Val<'a> {
    U(u64),
    F(f64),
    /// A joint pair, written as a JSON array of two numbers.
    F2([f64; 2]),
    S(&'a str),
}

/// One field of a channel's messages.
pub struct Field<T: 'static> {
    pub name: &'static str,
    pub get: for<'a> fn(&'a T) -> Val<'a>,
    /// Unit and meaning, the schema's `description`.
    pub doc: &'static str,
}

/// A channel: its topic, its schema's name, and its fields in order.
pub struct Channel<T: 'static> {
    pub topic: &'static str,
    /// Named after the sample type; for the stack's samples it is their iceoryx2 type name.
    pub schema_name: &'static str,
    pub doc: &'static str,
    /// The sample header, written as a nested `header` object when the sample has one.
    pub header: Option<fn(&T) -> &Header>,
    pub fields: &'static [Field<T>],
}

const HEADER_FIELDS: [(&str, &str); 4] = [
    ("layout_version", "layout version of the producer"),
    (
        "instance",
        "producer instance id (the fdi instance during a swap; 0 elsewhere)",
    ),
    ("tick", "the tick this sample belongs to"),
    (
        "stamp_ns",
        "CLOCK_MONOTONIC ns at which the producer published it",
    ),
];

fn header_vals(h: &Header) -> [u64; 4] {
    [
        h.layout_version as u64,
        h.instance as u64,
        h.tick,
        h.stamp_ns,
    ]
}

fn write_f64(buf: &mut Vec<u8>, v: f64) {
    // Debug prints the shortest text that reads back to the same bits, and it is valid JSON for
    // every finite value (`1.0`, `1e-300`); JSON has no NaN or infinity.
    if v.is_finite() {
        let _ = write!(buf, "{v:?}");
    } else {
        buf.extend_from_slice(b"null");
    }
}

fn write_str(buf: &mut Vec<u8>, s: &str) {
    buf.push(b'"');
    for c in s.chars() {
        match c {
            '"' => buf.extend_from_slice(b"\\\""),
            '\\' => buf.extend_from_slice(b"\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(buf, "\\u{:04x}", c as u32);
            }
            c => {
                let mut b = [0u8; 4];
                buf.extend_from_slice(c.encode_utf8(&mut b).as_bytes());
            }
        }
    }
    buf.push(b'"');
}

impl<T: Default> Channel<T> {
    /// The message as one JSON object, into `buf` (cleared first).
    pub fn encode(&self, v: &T, buf: &mut Vec<u8>) {
        buf.clear();
        buf.push(b'{');
        let mut first = true;
        if let Some(h) = self.header {
            let vals = header_vals(h(v));
            buf.extend_from_slice(b"\"header\":{");
            for (i, ((name, _), x)) in HEADER_FIELDS.iter().zip(vals).enumerate() {
                if i > 0 {
                    buf.push(b',');
                }
                let _ = write!(buf, "\"{name}\":{x}");
            }
            buf.push(b'}');
            first = false;
        }
        for f in self.fields {
            if !first {
                buf.push(b',');
            }
            first = false;
            let _ = write!(buf, "\"{}\":", f.name);
            match (f.get)(v) {
                Val::U(x) => {
                    let _ = write!(buf, "{x}");
                }
                Val::F(x) => write_f64(buf, x),
                Val::F2([a, b]) => {
                    buf.push(b'[');
                    write_f64(buf, a);
                    buf.push(b',');
                    write_f64(buf, b);
                    buf.push(b']');
                }
                Val::S(s) => write_str(buf, s),
            }
        }
        buf.push(b'}');
    }

    /// The JSON Schema (draft 2020-12) of the messages, as text.
    pub fn json_schema(&self) -> String {
        use serde_json::{json, Map, Value};
        let mut props = Map::new();
        let mut required = vec![];
        if self.header.is_some() {
            let mut h = Map::new();
            for (name, doc) in HEADER_FIELDS {
                h.insert(name.into(), json!({"type": "integer", "description": doc}));
            }
            props.insert(
                "header".into(),
                json!({"type": "object", "properties": h,
                       "required": HEADER_FIELDS.iter().map(|(n, _)| *n).collect::<Vec<_>>()}),
            );
            required.push("header");
        }
        for f in self.fields {
            let ty = match f.kind() {
                Kind::Integer => json!({"type": "integer", "description": f.doc}),
                Kind::Number => json!({"type": "number", "description": f.doc}),
                Kind::Pair => json!({"type": "array", "items": {"type": "number"},
                    "minItems": 2, "maxItems": 2,
                    "description": format!("{} (joints 1 and 2)", f.doc)}),
                Kind::String => json!({"type": "string", "description": f.doc}),
            };
            props.insert(f.name.into(), ty);
            required.push(f.name);
        }
        let v: Value = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.doc,
            "type": "object",
            "properties": props,
            "required": required,
        });
        v.to_string()
    }

    /// Flattened field paths in order (`header.tick`, `q[0]`, …): what a plot can address.
    pub fn paths(&self) -> Vec<String> {
        let mut out = vec![];
        if self.header.is_some() {
            out.extend(HEADER_FIELDS.iter().map(|(n, _)| format!("header.{n}")));
        }
        for f in self.fields {
            match f.kind() {
                Kind::Pair => {
                    out.push(format!("{}[0]", f.name));
                    out.push(format!("{}[1]", f.name));
                }
                _ => out.push(f.name.to_string()),
            }
        }
        out
    }
}

/// A field's JSON type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Integer,
    Number,
    Pair,
    String,
}

impl Val<'_> {
    pub fn kind(&self) -> Kind {
        match self {
            Val::U(_) => Kind::Integer,
            Val::F(_) => Kind::Number,
            Val::F2(_) => Kind::Pair,
            Val::S(_) => Kind::String,
        }
    }
}

impl<T: Default> Field<T> {
    /// Each accessor returns one variant for every sample, so a default sample tells the type.
    pub fn kind(&self) -> Kind {
        (self.get)(&T::default()).kind()
    }
}
