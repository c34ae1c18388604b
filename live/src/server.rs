//! The WebSocket side: accepts clients, runs the Foxglove handshake (subprotocol
//! `foxglove.websocket.v1`), advertises the channels and forwards what each client subscribed
//! to. One thread per client; the feed hands frames over through a bounded queue per client and
//! drops them for a client that does not keep up, so no client can hold the feed back.

use crate::protocol::{self, ClientOp};
use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::HeaderValue;
use tungstenite::Message;

/// Frames queued per client before the feed drops frames for it (about 1 s of every channel).
const QUEUE: usize = 1024;

struct Client {
    /// channel id → subscription ids of this client on it.
    subs: Arc<Mutex<HashMap<u32, Vec<u32>>>>,
    tx: SyncSender<Vec<u8>>,
    gone: Arc<AtomicBool>,
}

/// The connected clients, shared by the acceptor, the client threads and the feed.
#[derive(Clone, Default)]
pub struct Hub {
    clients: Arc<Mutex<Vec<Client>>>,
    /// Frames dropped for clients that did not keep up.
    pub dropped: Arc<AtomicU64>,
}

impl Hub {
    /// Sends a message on `channel` to every client subscribed to it.
    pub fn publish(&self, channel: u32, log_time_ns: u64, payload: &[u8]) {
        let mut clients = self.clients.lock().unwrap_or_else(|p| p.into_inner());
        clients.retain(|c| !c.gone.load(Ordering::Relaxed));
        for c in clients.iter() {
            // The lock is held over try_send, which never blocks: no copy of the ids per message.
            let subs = c.subs.lock().unwrap_or_else(|p| p.into_inner());
            let Some(ids) = subs.get(&channel) else {
                continue;
            };
            for &id in ids {
                // The one allocation per message and client: the frame moves to its thread.
                let mut frame = Vec::new();
                protocol::message_data(id, log_time_ns, payload, &mut frame);
                match c.tx.try_send(frame) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        self.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(TrySendError::Disconnected(_)) => c.gone.store(true, Ordering::Relaxed),
                }
            }
        }
    }
}

/// Accepts clients on `listener` until `stop` is set.
pub fn serve(
    listener: TcpListener,
    hub: Hub,
    name: String,
    channels: Vec<protocol::ChannelInfo>,
    stop: Arc<AtomicBool>,
) {
    // Non-blocking accept so that the thread notices `stop`.
    let _ = listener.set_nonblocking(true);
    let session = format!("{}-{}", std::process::id(), node::time::monotonic_ns());
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let (tx, rx) = mpsc::sync_channel(QUEUE);
                let subs = Arc::new(Mutex::new(HashMap::new()));
                let gone = Arc::new(AtomicBool::new(false));
                let client = Client {
                    subs: subs.clone(),
                    tx,
                    gone: gone.clone(),
                };
                let hello = (
                    protocol::server_info(&name, &session),
                    protocol::advertise(&channels),
                );
                let valid: Vec<u32> = channels.iter().map(|c| c.id).collect();
                let stop = stop.clone();
                let spawned = std::thread::Builder::new()
                    .name("live-client".into())
                    .spawn(move || {
                        if let Err(e) = run_client(stream, hello, &valid, subs, rx, &stop) {
                            eprintln!("live: client {peer}: {e}");
                        }
                        gone.store(true, Ordering::Relaxed);
                    });
                match spawned {
                    Ok(_) => {
                        eprintln!("live: client {peer} connected");
                        self_push(&hub, client);
                    }
                    Err(e) => eprintln!("live: cannot serve {peer}: {e}"),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => {
                eprintln!("live: accept failed: {e}");
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    }
}

fn self_push(hub: &Hub, c: Client) {
    hub.clients
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(c);
}

/// Answers the handshake with the Foxglove subprotocol when the client offers it.
#[allow(clippy::result_large_err)] // the signature is tungstenite's callback
fn choose_subprotocol(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == protocol::SUBPROTOCOL);
    if offered {
        resp.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(protocol::SUBPROTOCOL),
        );
    }
    Ok(resp)
}

fn run_client(
    stream: TcpStream,
    hello: (String, String),
    valid: &[u32],
    subs: Arc<Mutex<HashMap<u32, Vec<u32>>>>,
    rx: Receiver<Vec<u8>>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    let mut ws = tungstenite::accept_hdr(stream, choose_subprotocol)
        .map_err(|e| anyhow::anyhow!("handshake failed: {e}"))?;
    ws.send(Message::text(hello.0))?;
    ws.send(Message::text(hello.1))?;
    // Reads wait at most this long, then the queued frames are sent.
    ws.get_mut()
        .set_read_timeout(Some(Duration::from_millis(5)))?;
    while !stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(t)) => match protocol::parse_client(t.as_str()) {
                Ok(ClientOp::Subscribe(list)) => {
                    let mut s = subs.lock().unwrap_or_else(|p| p.into_inner());
                    for (id, ch) in list {
                        if valid.contains(&ch) {
                            s.entry(ch).or_default().push(id);
                        }
                    }
                }
                Ok(ClientOp::Unsubscribe(ids)) => {
                    let mut s = subs.lock().unwrap_or_else(|p| p.into_inner());
                    for v in s.values_mut() {
                        v.retain(|id| !ids.contains(id));
                    }
                }
                Ok(ClientOp::Other(_)) => {}
                Err(e) => eprintln!("live: {e}"),
            },
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return Ok(())
            }
            Err(e) => return Err(e.into()),
        }
        let mut sent = false;
        while let Ok(frame) = rx.try_recv() {
            ws.write(Message::binary(frame))?;
            sent = true;
        }
        if sent {
            ws.flush()?;
        }
    }
    let _ = ws.close(None);
    Ok(())
}
