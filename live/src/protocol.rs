//! The Foxglove WebSocket protocol (subprotocol `foxglove.websocket.v1`), the part a viewer of
//! JSON channels needs: the server's `serverInfo` and `advertise`, the client's `subscribe` and
//! `unsubscribe`, and binary `messageData` frames. Pure functions, so the encoding is tested
//! without sockets.

use serde_json::{json, Value};

pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Binary opcode of a message on a subscription.
const MESSAGE_DATA: u8 = 0x01;

/// One advertised channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub id: u32,
    pub topic: String,
    pub schema_name: String,
    pub schema: String,
}

/// The channels of report::channels, with ids 1.. in their order (the MCAP's order too).
pub fn channels() -> Vec<ChannelInfo> {
    report::channels::all()
        .into_iter()
        .enumerate()
        .map(|(i, (topic, name, schema))| ChannelInfo {
            id: i as u32 + 1,
            topic: topic.into(),
            schema_name: name.into(),
            schema,
        })
        .collect()
}

pub fn server_info(name: &str, session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

pub fn advertise(chs: &[ChannelInfo]) -> String {
    let list: Vec<Value> = chs
        .iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": "json",
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({"op": "advertise", "channels": list}).to_string()
}

/// A `messageData` frame: opcode, subscription id (u32 LE), log time (u64 ns LE), payload.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(13 + payload.len());
    out.push(MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&log_time_ns.to_le_bytes());
    out.extend_from_slice(payload);
}

/// Splits a `messageData` frame (what a client does).
#[cfg(test)]
fn parse_message_data(frame: &[u8]) -> Option<(u32, u64, &[u8])> {
    if frame.len() < 13 || frame[0] != MESSAGE_DATA {
        return None;
    }
    let sub = u32::from_le_bytes(frame[1..5].try_into().ok()?);
    let t = u64::from_le_bytes(frame[5..13].try_into().ok()?);
    Some((sub, t, &frame[13..]))
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientOp {
    /// (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    Unsubscribe(Vec<u32>),
    /// An operation this server does not offer (it advertised no capability for it).
    Other(String),
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ProtocolError {
    #[error("client message is not JSON: {0}")]
    NotJson(String),
    #[error("client message has no \"op\"")]
    NoOp,
    #[error("malformed {op}: {detail}")]
    Malformed { op: String, detail: String },
}

pub fn parse_client(text: &str) -> Result<ClientOp, ProtocolError> {
    let v: Value = serde_json::from_str(text).map_err(|e| ProtocolError::NotJson(e.to_string()))?;
    let op = v
        .get("op")
        .and_then(Value::as_str)
        .ok_or(ProtocolError::NoOp)?;
    let bad = |detail: &str| ProtocolError::Malformed {
        op: op.to_string(),
        detail: detail.to_string(),
    };
    let u32_of = |x: Option<&Value>| {
        x.and_then(Value::as_u64)
            .and_then(|n| u32::try_from(n).ok())
    };
    match op {
        "subscribe" => {
            let subs = v
                .get("subscriptions")
                .and_then(Value::as_array)
                .ok_or_else(|| bad("no subscriptions array"))?;
            subs.iter()
                .map(
                    |s| match (u32_of(s.get("id")), u32_of(s.get("channelId"))) {
                        (Some(id), Some(ch)) => Ok((id, ch)),
                        _ => Err(bad("a subscription needs a u32 id and channelId")),
                    },
                )
                .collect::<Result<Vec<_>, _>>()
                .map(ClientOp::Subscribe)
        }
        "unsubscribe" => {
            let ids = v
                .get("subscriptionIds")
                .and_then(Value::as_array)
                .ok_or_else(|| bad("no subscriptionIds array"))?;
            ids.iter()
                .map(|x| u32_of(Some(x)).ok_or_else(|| bad("a subscription id is a u32")))
                .collect::<Result<Vec<_>, _>>()
                .map(ClientOp::Unsubscribe)
        }
        other => Ok(ClientOp::Other(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advertise_lists_every_channel_with_its_json_schema() {
        let chs = channels();
        let v: Value = serde_json::from_str(&advertise(&chs)).unwrap();
        assert_eq!(v["op"], "advertise");
        let list = v["channels"].as_array().unwrap();
        assert_eq!(list.len(), chs.len());
        assert_eq!(list[0]["topic"], "/state");
        assert_eq!(list[0]["id"], 1);
        assert_eq!(list[0]["schemaName"], "ftc.StateSample.v2");
        assert_eq!(list[0]["schemaEncoding"], "jsonschema");
        let schema: Value = serde_json::from_str(list[0]["schema"].as_str().unwrap()).unwrap();
        assert!(schema["properties"]["q"].is_object());
    }

    #[test]
    fn message_data_round_trips() {
        let mut f = vec![];
        message_data(7, 1_700_000_000_000_000_001, b"{\"a\":1}", &mut f);
        assert_eq!(f[0], 1);
        assert_eq!(
            parse_message_data(&f),
            Some((7, 1_700_000_000_000_000_001, &b"{\"a\":1}"[..]))
        );
        assert_eq!(parse_message_data(&f[..12]), None);
    }

    #[test]
    fn client_ops_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_client(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":1},{"id":5,"channelId":3}]}"#
            ),
            Ok(ClientOp::Subscribe(vec![(0, 1), (5, 3)]))
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0]}"#),
            Ok(ClientOp::Unsubscribe(vec![0]))
        );
        assert_eq!(
            parse_client(r#"{"op":"advertise","channels":[]}"#),
            Ok(ClientOp::Other("advertise".into()))
        );
        assert!(matches!(
            parse_client("nope"),
            Err(ProtocolError::NotJson(_))
        ));
        assert_eq!(parse_client("{}"), Err(ProtocolError::NoOp));
        assert!(matches!(
            parse_client(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#),
            Err(ProtocolError::Malformed { .. })
        ));
    }
}
