//! The live view (`graspd run --viewer [ADDR]`): a Foxglove WebSocket server, written
//! here from the public protocol descriptions (RFC 6455 for WebSocket, the Foxglove
//! WebSocket protocol v1, subprotocol `foxglove.websocket.v1`). Foxglove connects with
//! *Open connection → Foxglove WebSocket → ws://ADDR*.
//!
//! What it speaks: on connect the server sends `serverInfo` and `advertise` (every
//! channel so far; later channels are advertised as they appear) as JSON text frames; the
//! client's `subscribe` / `unsubscribe` text frames choose channels; each message goes to
//! each subscriber as a binary frame `0x01, subscription id (u32 LE), log time (u64 LE
//! ns), JSON payload`. Nothing else (no parameters, services or client publishing).
//!
//! Threads: one accepts connections, one per client reads its frames; messages are
//! written by the caller's thread (the recorder), each client's socket with a 200 ms write
//! timeout — a client that cannot keep up is dropped, never waited for.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::json;

use super::topics::base64;

/// The WebSocket subprotocol of Foxglove's protocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The address `--viewer` listens on without one (Foxglove's default port).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// The GUID of RFC 6455 §1.3 for `Sec-WebSocket-Accept`.
const WS_GUID: &str = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";
/// Longest client frame read (bytes); subscriptions are small.
const MAX_CLIENT_FRAME: u64 = 1 << 20;

/// SHA-1 (FIPS 180-4), for the WebSocket handshake only.
pub fn sha1(data: &[u8]) -> [u8; 20] {
    let mut h: [u32; 5] = [
        0x6745_2301,
        0xEFCD_AB89,
        0x98BA_DCFE,
        0x1032_5476,
        0xC3D2_E1F0,
    ];
    let mut message = data.to_vec();
    let bit_len = (data.len() as u64).wrapping_mul(8);
    message.push(0x80);
    while message.len() % 64 != 56 {
        message.push(0);
    }
    message.extend_from_slice(&bit_len.to_be_bytes());
    for block in message.chunks(64) {
        let mut w = [0u32; 80];
        for (i, word) in block.chunks(4).enumerate() {
            w[i] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for i in 16..80 {
            w[i] = (w[i - 3] ^ w[i - 8] ^ w[i - 14] ^ w[i - 16]).rotate_left(1);
        }
        let [mut a, mut b, mut c, mut d, mut e] = h;
        for (i, wi) in w.iter().enumerate() {
            let (f, k) = match i {
                0..=19 => ((b & c) | (!b & d), 0x5A82_7999),
                20..=39 => (b ^ c ^ d, 0x6ED9_EBA1),
                40..=59 => ((b & c) | (b & d) | (c & d), 0x8F1B_BCDC),
                _ => (b ^ c ^ d, 0xCA62_C1D6),
            };
            let t = a
                .rotate_left(5)
                .wrapping_add(f)
                .wrapping_add(e)
                .wrapping_add(k)
                .wrapping_add(*wi);
            e = d;
            d = c;
            c = b.rotate_left(30);
            b = a;
            a = t;
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e]) {
            *x = x.wrapping_add(y);
        }
    }
    let mut out = [0u8; 20];
    for (i, x) in h.iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(&x.to_be_bytes());
    }
    out
}

/// `Sec-WebSocket-Accept` for a client's `Sec-WebSocket-Key` (RFC 6455 §4.2.2).
pub fn accept_key(key: &str) -> String {
    base64(&sha1(format!("{}{WS_GUID}", key.trim()).as_bytes()))
}

/// One server → client frame (unmasked, unfragmented): opcode 1 text, 2 binary.
pub fn frame(opcode: u8, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 10);
    out.push(0x80 | opcode);
    match payload.len() {
        n if n < 126 => out.push(n as u8),
        n if n <= u16::MAX as usize => {
            out.push(126);
            out.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            out.push(127);
            out.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    out.extend_from_slice(payload);
    out
}

/// Reads one client frame: `(opcode, unmasked payload)`; `None` at the end of the stream
/// or on a frame larger than [`MAX_CLIENT_FRAME`].
fn read_frame(stream: &mut impl Read) -> Option<(u8, Vec<u8>)> {
    let mut head = [0u8; 2];
    stream.read_exact(&mut head).ok()?;
    let opcode = head[0] & 0x0F;
    let masked = head[1] & 0x80 != 0;
    let len = match head[1] & 0x7F {
        126 => {
            let mut b = [0u8; 2];
            stream.read_exact(&mut b).ok()?;
            u16::from_be_bytes(b) as u64
        }
        127 => {
            let mut b = [0u8; 8];
            stream.read_exact(&mut b).ok()?;
            u64::from_be_bytes(b)
        }
        n => n as u64,
    };
    if len > MAX_CLIENT_FRAME {
        return None;
    }
    let mut mask = [0u8; 4];
    if masked {
        stream.read_exact(&mut mask).ok()?;
    }
    let mut payload = vec![0u8; len as usize];
    stream.read_exact(&mut payload).ok()?;
    if masked {
        for (i, b) in payload.iter_mut().enumerate() {
            *b ^= mask[i % 4];
        }
    }
    Some((opcode, payload))
}

/// A channel as advertised.
#[derive(Debug, Clone)]
struct Channel {
    id: u32,
    topic: String,
    schema_name: String,
    schema: String,
}

impl Channel {
    fn json(&self) -> serde_json::Value {
        json!({
            "id": self.id, "topic": self.topic, "encoding": "json",
            "schemaName": self.schema_name, "schema": self.schema, "schemaEncoding": "jsonschema"
        })
    }
}

struct Client {
    stream: TcpStream,
    /// `(subscription id, channel id)`.
    subscriptions: Arc<Mutex<Vec<(u32, u32)>>>,
    alive: Arc<AtomicBool>,
}

#[derive(Default)]
struct Inner {
    channels: Mutex<Vec<Channel>>,
    clients: Mutex<Vec<Client>>,
    stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The running server; dropping it stops accepting and closes the clients.
pub struct LiveServer {
    inner: Arc<Inner>,
    addr: SocketAddr,
}

impl LiveServer {
    /// Listens on `addr` (e.g. [`DEFAULT_ADDR`]; port 0 = any free port).
    pub fn bind(addr: &str) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let inner = Arc::new(Inner::default());
        let shared = Arc::clone(&inner);
        std::thread::Builder::new()
            .name("viewer-accept".into())
            .spawn(move || accept_loop(&listener, &shared))?;
        Ok(LiveServer { inner, addr })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Advertises channel `id` to every client (and to those that connect later).
    pub fn advertise(&self, id: u32, topic: &str, schema_name: &str, schema: &str) {
        let channel = Channel {
            id,
            topic: topic.into(),
            schema_name: schema_name.into(),
            schema: schema.into(),
        };
        let message = json!({"op": "advertise", "channels": [channel.json()]}).to_string();
        let mut channels = lock(&self.inner.channels);
        channels.push(channel);
        let mut clients = lock(&self.inner.clients);
        let text = frame(1, message.as_bytes());
        clients
            .retain_mut(|c| c.alive.load(Ordering::Relaxed) && c.stream.write_all(&text).is_ok());
    }

    /// Sends a message of channel `id` to its subscribers.
    pub fn publish(&self, id: u32, log_time_ns: u64, data: &[u8]) {
        let mut clients = lock(&self.inner.clients);
        if clients.is_empty() {
            return;
        }
        clients.retain_mut(|c| {
            if !c.alive.load(Ordering::Relaxed) {
                return false;
            }
            let subs: Vec<u32> = lock(&c.subscriptions)
                .iter()
                .filter(|(_, ch)| *ch == id)
                .map(|(s, _)| *s)
                .collect();
            for sub in subs {
                let mut payload = Vec::with_capacity(data.len() + 13);
                payload.push(0x01);
                payload.extend_from_slice(&sub.to_le_bytes());
                payload.extend_from_slice(&log_time_ns.to_le_bytes());
                payload.extend_from_slice(data);
                if c.stream.write_all(&frame(2, &payload)).is_err() {
                    c.alive.store(false, Ordering::Relaxed);
                    return false;
                }
            }
            true
        });
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        lock(&self.inner.clients)
            .iter()
            .filter(|c| c.alive.load(Ordering::Relaxed))
            .count()
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::Relaxed);
        for c in lock(&self.inner.clients).iter_mut() {
            let _ = c.stream.write_all(&frame(8, &[]));
            let _ = c.stream.shutdown(std::net::Shutdown::Both);
        }
    }
}

fn accept_loop(listener: &TcpListener, inner: &Arc<Inner>) {
    while !inner.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let inner = Arc::clone(inner);
                let _ = std::thread::Builder::new()
                    .name("viewer-client".into())
                    .spawn(move || serve_client(stream, &inner));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// Reads the HTTP upgrade request (at most 16 kB); the headers, lower-cased names.
fn read_request(stream: &mut TcpStream) -> Option<Vec<(String, String)>> {
    let mut request = Vec::new();
    let mut byte = [0u8; 1];
    while !request.ends_with(b"\r\n\r\n") {
        if request.len() > 16 * 1024 || stream.read_exact(&mut byte).is_err() {
            return None;
        }
        request.push(byte[0]);
    }
    let text = String::from_utf8_lossy(&request);
    Some(
        text.lines()
            .skip(1)
            .filter_map(|l| l.split_once(':'))
            .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
            .collect(),
    )
}

fn serve_client(mut stream: TcpStream, inner: &Arc<Inner>) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
    let Some(headers) = read_request(&mut stream) else {
        return;
    };
    let header = |name: &str| {
        headers
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    };
    let Some(key) = header("sec-websocket-key") else {
        let _ = stream.write_all(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n");
        return;
    };
    let offered = header("sec-websocket-protocol")
        .is_some_and(|p| p.split(',').any(|s| s.trim() == SUBPROTOCOL));
    let response = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Accept: {}\r\n{}\r\n",
        accept_key(key),
        if offered {
            format!("Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n")
        } else {
            String::new()
        }
    );
    if stream.write_all(response.as_bytes()).is_err() {
        return;
    }
    let _ = stream.set_read_timeout(None);
    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
    let _ = stream.set_nodelay(true);
    let info = json!({
        "op": "serverInfo", "name": concat!("graspd ", env!("CARGO_PKG_VERSION")),
        "capabilities": [], "supportedEncodings": [], "metadata": {},
    })
    .to_string();
    let subscriptions = Arc::new(Mutex::new(Vec::new()));
    let alive = Arc::new(AtomicBool::new(true));
    {
        // Channels first, then clients: the lock order of `advertise`.
        let channels = lock(&inner.channels);
        let advertise = json!({
            "op": "advertise",
            "channels": channels.iter().map(Channel::json).collect::<Vec<_>>(),
        })
        .to_string();
        if stream.write_all(&frame(1, info.as_bytes())).is_err()
            || stream.write_all(&frame(1, advertise.as_bytes())).is_err()
        {
            return;
        }
        let Ok(writer) = stream.try_clone() else {
            return;
        };
        lock(&inner.clients).push(Client {
            stream: writer,
            subscriptions: Arc::clone(&subscriptions),
            alive: Arc::clone(&alive),
        });
    }
    while let Some((opcode, payload)) = read_frame(&mut stream) {
        match opcode {
            1 => {
                let Ok(message) = serde_json::from_slice::<serde_json::Value>(&payload) else {
                    continue;
                };
                let mut subs = lock(&subscriptions);
                match message["op"].as_str() {
                    Some("subscribe") => {
                        for s in message["subscriptions"].as_array().into_iter().flatten() {
                            if let (Some(id), Some(ch)) =
                                (s["id"].as_u64(), s["channelId"].as_u64())
                            {
                                subs.push((id as u32, ch as u32));
                            }
                        }
                    }
                    Some("unsubscribe") => {
                        let ids: Vec<u64> = message["subscriptionIds"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .filter_map(|v| v.as_u64())
                            .collect();
                        subs.retain(|(id, _)| !ids.contains(&(*id as u64)));
                    }
                    _ => {}
                }
            }
            8 => break,
            _ => {}
        }
    }
    alive.store(false, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha1_and_the_accept_key_match_their_standards() {
        let hex: String = sha1(b"abc").iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "a9993e364706816aba3e25717850c26c9cd0d89d");
        let long: String = sha1(&[b'a'; 1000])
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(long, "291e9a6c66994949b57ba5e650361e98fc36b1ba");
        // RFC 6455 §1.3's example.
        assert_eq!(
            accept_key("dGhlIHNhbXBsZSBub25jZQ=="),
            "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="
        );
    }

    #[test]
    fn frames_carry_their_length_in_the_right_width() {
        assert_eq!(frame(1, b"hi"), vec![0x81, 2, b'h', b'i']);
        let f = frame(2, &[0u8; 300]);
        assert_eq!(&f[..4], &[0x82, 126, 1, 44]);
        let f = frame(2, &vec![0u8; 70_000]);
        assert_eq!(f[1], 127);
        assert_eq!(u64::from_be_bytes(f[2..10].try_into().expect("8")), 70_000);
    }

    /// A client as Foxglove is one: handshake, frames, masked text frames up.
    struct TestClient {
        stream: TcpStream,
    }

    impl TestClient {
        fn connect(addr: SocketAddr) -> (Self, String) {
            let mut stream = TcpStream::connect(addr).expect("connect");
            stream
                .set_read_timeout(Some(Duration::from_secs(10)))
                .expect("timeout");
            stream
                .write_all(
                    b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
                      Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
                      Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n",
                )
                .expect("request");
            let headers = read_request(&mut stream).expect("response");
            let text = headers
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect::<Vec<_>>()
                .join("\n");
            (TestClient { stream }, text)
        }
        fn next(&mut self) -> (u8, Vec<u8>) {
            read_frame(&mut self.stream).expect("a frame")
        }
        fn send_text(&mut self, text: &str) {
            let mask = [1u8, 2, 3, 4];
            let mut f = vec![0x81, 0x80 | 126];
            f.extend_from_slice(&(text.len() as u16).to_be_bytes());
            f.extend_from_slice(&mask);
            f.extend(text.bytes().enumerate().map(|(i, b)| b ^ mask[i % 4]));
            self.stream.write_all(&f).expect("send");
        }
    }

    #[test]
    fn a_client_is_advertised_channels_subscribes_and_gets_binary_messages() {
        let server = LiveServer::bind("127.0.0.1:0").expect("bind");
        server.advertise(1, "/early", "graspd.A", "{}");
        let (mut client, headers) = TestClient::connect(server.local_addr());
        assert!(
            headers.contains("sec-websocket-accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo="),
            "{headers}"
        );
        assert!(
            headers.contains("sec-websocket-protocol: foxglove.websocket.v1"),
            "{headers}"
        );
        let (op, info) = client.next();
        let info: serde_json::Value = serde_json::from_slice(&info).expect("json");
        assert_eq!((op, info["op"].as_str()), (1, Some("serverInfo")));
        let (_, first) = client.next();
        let first: serde_json::Value = serde_json::from_slice(&first).expect("json");
        assert_eq!(first["channels"][0]["topic"], "/early");
        // Wait until the server registered the client, then advertise a new channel.
        while server.clients() == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
        server.advertise(2, "/late", "foxglove.SceneUpdate", "{}");
        let (_, late) = client.next();
        let late: serde_json::Value = serde_json::from_slice(&late).expect("json");
        assert_eq!(late["op"], "advertise");
        assert_eq!(late["channels"][0]["schemaEncoding"], "jsonschema");
        client.send_text(&format!(
            "{{\"op\":\"subscribe\",\"subscriptions\":[{{\"id\":7,\"channelId\":2}}]}}{}",
            " ".repeat(130)
        ));
        // Publish until the subscription is in place (the client thread reads it).
        let payload = br#"{"x":1}"#;
        let server = Arc::new(server);
        let received = Arc::new(AtomicBool::new(false));
        let publisher = std::thread::spawn({
            let (s, received) = (Arc::clone(&server), Arc::clone(&received));
            move || {
                for _ in 0..500 {
                    if received.load(Ordering::Relaxed) {
                        break;
                    }
                    s.publish(1, 5, b"{}");
                    s.publish(2, 42, payload);
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        });
        let (op, data) = client.next();
        received.store(true, Ordering::Relaxed);
        assert_eq!(op, 2, "binary");
        assert_eq!(data[0], 0x01);
        assert_eq!(u32::from_le_bytes(data[1..5].try_into().expect("4")), 7);
        assert_eq!(u64::from_le_bytes(data[5..13].try_into().expect("8")), 42);
        assert_eq!(&data[13..], payload);
        drop(client);
        let _ = publisher.join();
    }
}
