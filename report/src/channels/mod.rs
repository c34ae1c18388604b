//! The channels a run is seen through outside the stack: topic names, JSON Schemas and the JSON
//! encoding of each message. `recording.mcap` ([`crate::mcap`]) and the live Foxglove view (crate
//! `live`) both take them from here, so a layout made on a recording works live and the other way
//! round. docs/INTERFACES.md ("Channels of the recording and the live view") lists them.
//!
//! Every channel is a table of fields with the accessor that reads each from its sample: the
//! schema, the encoder and the documentation come from the same table, as the CSV's columns do
//! in [`crate::record`]. Encoding writes into a caller's buffer and allocates nothing once that
//! buffer has grown to a message's size.
//!
//! The pieces: [`table`] (a channel as a table of fields, its encoder and its schema),
//! [`samples`] (the channels of the stack's samples, the derived timing and the residual bands),
//! [`events`] (the events channel and the tracker that derives it); this module holds the
//! `field!` shorthand the tables are written with, and the lists of every channel.

macro_rules! field {
    ($name:literal, |$s:ident| $e:expr, $doc:literal) => {
        Field {
            name: $name,
            get: |$s| $e,
            doc: $doc,
        }
    };
}

// Declared after `field!`: a `macro_rules!` macro is visible only to the modules that follow it.
mod events;
mod samples;
mod table;

#[cfg(test)]
mod layout_tests;
#[cfg(test)]
mod tests;

pub use events::{Event, EventKind, EventTracker, EVENTS};
pub use samples::{Bands, BANDS, BANDS_EVERY, FAULTS, FDI, GAINS, STATE, TIMING, TORQUE};
pub use table::{Channel, Field, Kind, Val};

fn doc_line<T: Default>(c: &Channel<T>) -> String {
    let mut fields: Vec<&str> = vec![];
    if c.header.is_some() {
        fields.push("header");
    }
    fields.extend(c.fields.iter().map(|f| f.name));
    format!(
        "- `{}` (`{}`): {}. Fields: `{}`.",
        c.topic,
        c.schema_name,
        c.doc,
        fields.join(", ")
    )
}

/// One line per channel (topic, schema, what it holds, its fields), as docs/INTERFACES.md
/// lists them; a test keeps the two equal.
pub fn doc_lines() -> Vec<String> {
    vec![
        doc_line(&STATE),
        doc_line(&TORQUE),
        doc_line(&FDI),
        doc_line(&GAINS),
        doc_line(&FAULTS),
        doc_line(&TIMING),
        doc_line(&BANDS),
        doc_line(&EVENTS),
    ]
}

/// Every channel's topic, schema name and JSON Schema, in the order a writer adds them.
pub fn all() -> Vec<(&'static str, &'static str, String)> {
    vec![
        (STATE.topic, STATE.schema_name, STATE.json_schema()),
        (TORQUE.topic, TORQUE.schema_name, TORQUE.json_schema()),
        (FDI.topic, FDI.schema_name, FDI.json_schema()),
        (GAINS.topic, GAINS.schema_name, GAINS.json_schema()),
        (FAULTS.topic, FAULTS.schema_name, FAULTS.json_schema()),
        (TIMING.topic, TIMING.schema_name, TIMING.json_schema()),
        (BANDS.topic, BANDS.schema_name, BANDS.json_schema()),
        (EVENTS.topic, EVENTS.schema_name, EVENTS.json_schema()),
    ]
}
