//! `hil-sim bus serve`: a virtual CAN bus that speaks the socketcand
//! protocol, so python-can, our [`super::Client`] and any other socketcand
//! client share one bus on machines without `vcan`.
//!
//! Every frame a client sends goes to every other ready client that opened
//! the same channel (a SocketCAN socket does not see its own frames either),
//! with the server's receive time as its time stamp, and into the bus log
//! ([`BusServer::log`], written as a candump file by [`super::super::candump`]).
//!
//! Bounds: at most [`ServerConfig::max_clients`] clients, messages of at
//! most [`ServerConfig::max_line`] bytes, at most [`ServerConfig::queue_frames`]
//! frames waiting per client (a client that does not read loses frames,
//! counted in [`BusStats::dropped`], it does not stall the bus). Malformed
//! input gets `< error ... >` and the connection stays up.
//!
//! ```
//! use headway_hil::bus::socketcand::{server::{BusServer, ServerConfig}, Client};
//! use headway_hil::bus::CanBus;
//! use std::time::Duration;
//! let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default())?;
//! let addr = server.addr().to_string();
//! let mut a = Client::connect(&addr, "vcan0", Duration::from_secs(2))?;
//! let mut b = Client::connect(&addr, "vcan0", Duration::from_secs(2))?;
//! server.wait_ready(2, Duration::from_secs(2))?;
//! let f = headway_firmware::wire::CanFrame::try_new(0x110, &[1, 2, 3]).unwrap();
//! a.send(&f)?;
//! assert_eq!(b.recv(Duration::from_secs(2))?, Some(f));
//! assert_eq!(server.log().len(), 1);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use headway_firmware::wire::CanFrame;

use super::session::{Action, Session, State};
use super::{format_frame, Splitter};

/// Limits and timing of the server.
///
/// ```
/// let c = headway_hil::bus::socketcand::server::ServerConfig::default();
/// assert_eq!((c.max_clients, c.max_line, c.queue_frames), (16, 256, 4096));
/// assert_eq!(c.handshake_timeout_ms, 5_000);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ServerConfig {
    /// Most clients connected at once; one more gets `< error ... >` and is closed.
    pub max_clients: usize,
    /// Longest message, bytes (`< send 7FF 8 ff ... >` is 40).
    pub max_line: usize,
    /// Frames queued per client before further frames to it are dropped.
    pub queue_frames: usize,
    /// A client counts as ready (frames flow to it) this long after its
    /// `rawmode` was acknowledged, or as soon as it sends anything after
    /// that: python-can reads the `< ok >` on its own and would choke on a
    /// frame in the same read. ms.
    pub ready_delay_ms: u64,
    /// Keep every frame in the bus log.
    pub log_frames: bool,
    /// A client that has not reached raw mode this long after it connected
    /// is told so and closed, so silent connections cannot hold every
    /// place. ms.
    #[serde(default = "default_handshake_timeout_ms")]
    pub handshake_timeout_ms: u64,
}

fn default_handshake_timeout_ms() -> u64 {
    5_000
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            max_clients: 16,
            max_line: 256,
            queue_frames: 4096,
            ready_delay_ms: 50,
            log_frames: true,
            handshake_timeout_ms: default_handshake_timeout_ms(),
        }
    }
}

impl ServerConfig {
    /// Limits a server can work with: at least one client, one queued
    /// frame, a line that holds a frame and a handshake time (errors name
    /// the field and the `hil-sim bus serve` flag).
    ///
    /// ```
    /// use headway_hil::bus::socketcand::server::ServerConfig;
    /// assert!(ServerConfig::default().validate().is_ok());
    /// let e = ServerConfig { max_clients: 0, ..Default::default() }.validate().unwrap_err();
    /// assert!(e.to_string().contains("--max-clients 0"), "{e}");
    /// let e = ServerConfig { queue_frames: 0, ..Default::default() }.validate().unwrap_err();
    /// assert!(e.to_string().contains("--queue-frames 0"), "{e}");
    /// ```
    pub fn validate(&self) -> Result<()> {
        if self.max_clients == 0 {
            bail!("--max-clients 0 (max_clients): the bus needs at least 1 client");
        }
        if self.queue_frames == 0 {
            bail!("--queue-frames 0 (queue_frames): every frame to a client would be dropped; give at least 1");
        }
        if self.max_line < 40 {
            bail!(
                "max_line {}: a `< send 7FF 8 ... >` message is 40 bytes",
                self.max_line
            );
        }
        if self.handshake_timeout_ms == 0 {
            bail!("handshake_timeout_ms 0: no client could open a channel");
        }
        Ok(())
    }
}

/// One frame seen on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedFrame {
    /// Server receive time, s since the Unix epoch.
    pub time_s: f64,
    /// The frame.
    pub frame: CanFrame,
}

/// Counters of a running server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct BusStats {
    /// Frames received from clients.
    pub frames: u64,
    /// Frames not delivered to a client because its queue was full.
    pub dropped: u64,
    /// Malformed messages answered with `< error ... >`.
    pub errors: u64,
    /// Clients refused because `max_clients` were connected.
    pub refused: u64,
}

struct Slot {
    id: u64,
    channel: Option<String>,
    ready: Option<Instant>,
    tx: SyncSender<String>,
    stream: TcpStream,
}

#[derive(Default)]
struct Shared {
    clients: Mutex<Vec<Slot>>,
    log: Mutex<Vec<LoggedFrame>>,
    frames: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
    refused: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A running socketcand-compatible bus; stopped (all clients closed) on drop.
pub struct BusServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl BusServer {
    /// Bind `addr` (port 0 picks one, see [`BusServer::addr`]) and serve on
    /// background threads.
    pub fn spawn(addr: impl ToSocketAddrs, config: ServerConfig) -> Result<Self> {
        config.validate()?;
        let listener = TcpListener::bind(addr).context("bind the socketcand listen address")?;
        let addr = listener.local_addr().context("local address")?;
        listener
            .set_nonblocking(true)
            .context("set the listener non-blocking")?;
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Shared::default());
        let (s, sh) = (Arc::clone(&stop), Arc::clone(&shared));
        let thread = std::thread::Builder::new()
            .name(format!("socketcand {addr}"))
            .spawn(move || accept_loop(listener, config, s, sh))
            .context("spawn the socketcand accept thread")?;
        Ok(Self {
            addr,
            stop,
            shared,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Frames seen so far, in bus order.
    pub fn log(&self) -> Vec<LoggedFrame> {
        lock(&self.shared.log).clone()
    }

    /// Counters so far.
    pub fn stats(&self) -> BusStats {
        BusStats {
            frames: self.shared.frames.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
            errors: self.shared.errors.load(Ordering::Relaxed),
            refused: self.shared.refused.load(Ordering::Relaxed),
        }
    }

    /// Clients in raw mode that frames flow to now.
    pub fn ready_clients(&self) -> usize {
        let now = Instant::now();
        lock(&self.shared.clients)
            .iter()
            .filter(|c| c.ready.is_some_and(|r| r <= now))
            .count()
    }

    /// Wait until at least `n` clients are ready (error after `timeout`).
    pub fn wait_ready(&self, n: usize, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while self.ready_clients() < n {
            if Instant::now() > deadline {
                bail!(
                    "{} of {n} socketcand clients ready after {timeout:?}",
                    self.ready_clients()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    /// Stop accepting and close every client.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for c in lock(&self.shared.clients).iter() {
            let _ = c.stream.shutdown(Shutdown::Both);
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BusServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(
    listener: TcpListener,
    config: ServerConfig,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
) {
    let mut next_id = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                next_id += 1;
                if let Err(e) = admit(stream, next_id, &config, &shared, &stop) {
                    eprintln!("hil-sim bus: client {next_id}: {e:#}");
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

fn admit(
    stream: TcpStream,
    id: u64,
    config: &ServerConfig,
    shared: &Arc<Shared>,
    stop: &Arc<AtomicBool>,
) -> Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    let mut clients = lock(&shared.clients);
    if clients.len() >= config.max_clients {
        shared.refused.fetch_add(1, Ordering::Relaxed);
        let mut s = stream;
        let _ = s.write_all(b"< error too many clients >");
        let _ = s.shutdown(Shutdown::Both);
        return Ok(());
    }
    let (tx, rx) = sync_channel::<String>(config.queue_frames.max(1));
    // `< hi >` first, through the queue so the writer keeps the order.
    tx.try_send("< hi >".into()).ok();
    let writer = stream.try_clone()?;
    let reader = stream.try_clone()?;
    clients.push(Slot {
        id,
        channel: None,
        ready: None,
        tx,
        stream,
    });
    drop(clients);
    std::thread::Builder::new()
        .name(format!("socketcand tx {id}"))
        .spawn(move || write_loop(writer, rx))?;
    let (cfg, sh, st) = (config.clone(), Arc::clone(shared), Arc::clone(stop));
    std::thread::Builder::new()
        .name(format!("socketcand rx {id}"))
        .spawn(move || {
            read_loop(reader, id, &cfg, &sh, &st);
            let mut clients = lock(&sh.clients);
            if let Some(i) = clients.iter().position(|c| c.id == id) {
                let c = clients.swap_remove(i);
                let _ = c.stream.shutdown(Shutdown::Both);
            }
        })?;
    Ok(())
}

fn write_loop(mut stream: TcpStream, rx: Receiver<String>) {
    while let Ok(msg) = rx.recv() {
        // Coalesce what is already queued into one write (frames only: the
        // handshake replies are alone in the queue when they are sent).
        let mut out = msg.into_bytes();
        while let Ok(more) = rx.try_recv() {
            out.extend_from_slice(more.as_bytes());
            if out.len() > 16 * 1024 {
                break;
            }
        }
        if stream.write_all(&out).is_err() {
            return;
        }
    }
}

fn reply(shared: &Shared, id: u64, msg: String) {
    if let Some(c) = lock(&shared.clients).iter().find(|c| c.id == id) {
        let _ = c.tx.try_send(msg);
    }
}

fn read_loop(
    mut stream: TcpStream,
    id: u64,
    config: &ServerConfig,
    shared: &Shared,
    stop: &AtomicBool,
) {
    let mut split = Splitter::new(config.max_line);
    let mut buf = [0u8; 4096];
    let mut session = Session::new();
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let handshake_deadline = Instant::now() + Duration::from_millis(config.handshake_timeout_ms);
    while !stop.load(Ordering::Relaxed) {
        if !matches!(session.state(), State::Raw(_)) && Instant::now() > handshake_deadline {
            shared.errors.fetch_add(1, Ordering::Relaxed);
            let _ = stream.write_all(
                format!(
                    "< error no rawmode within {} ms, closing >",
                    config.handshake_timeout_ms
                )
                .as_bytes(),
            );
            return;
        }
        let n = match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            Err(_) => return,
        };
        split.push(&buf[..n]);
        loop {
            let msg = match split.next_message() {
                Ok(Some(m)) => m,
                Ok(None) => break,
                Err(e) => {
                    shared.errors.fetch_add(1, Ordering::Relaxed);
                    reply(
                        shared,
                        id,
                        format!("< error {} >", sanitize(&e.to_string())),
                    );
                    continue;
                }
            };
            if let Err(e) = handle(&msg, id, &mut session, config, shared) {
                shared.errors.fetch_add(1, Ordering::Relaxed);
                reply(
                    shared,
                    id,
                    format!("< error {} >", sanitize(&format!("{e:#}"))),
                );
            }
        }
    }
}

/// Error text without the characters that delimit messages: `<` and `>`
/// become `[` and `]` (so a quoted `< open CHANNEL >` stays readable),
/// other non-ASCII and control characters `?`.
///
/// ```ignore
/// assert_eq!(sanitize("expected `< open CH >`"), "expected `[ open CH ]`");
/// ```
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '<' => '[',
            '>' => ']',
            c if !c.is_ascii() || c.is_ascii_control() => '?',
            c => c,
        })
        .take(120)
        .collect()
}

/// Run `msg` through the client's [`Session`] and do what it says.
fn handle(
    msg: &str,
    id: u64,
    session: &mut Session,
    config: &ServerConfig,
    shared: &Shared,
) -> Result<()> {
    match session.on_message(msg)? {
        Action::Opened(channel) => {
            let mut clients = lock(&shared.clients);
            let c = clients
                .iter_mut()
                .find(|c| c.id == id)
                .context("client gone")?;
            c.channel = Some(channel);
            let _ = c.tx.try_send("< ok >".into());
        }
        Action::RawMode => {
            let mut clients = lock(&shared.clients);
            let c = clients
                .iter_mut()
                .find(|c| c.id == id)
                .context("client gone")?;
            c.ready = Some(Instant::now() + Duration::from_millis(config.ready_delay_ms));
            let _ = c.tx.try_send("< ok >".into());
        }
        Action::Echo => reply(shared, id, "< echo >".into()),
        Action::Broadcast(frame) => broadcast(frame, id, config, shared),
    }
    Ok(())
}

fn now_epoch() -> (u64, u32, f64) {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    (d.as_secs(), d.subsec_micros(), d.as_secs_f64())
}

fn broadcast(frame: CanFrame, from: u64, config: &ServerConfig, shared: &Shared) {
    let (sec, usec, t) = now_epoch();
    let now = Instant::now();
    let msg = format_frame(&frame, sec, usec);
    shared.frames.fetch_add(1, Ordering::Relaxed);
    let mut clients = lock(&shared.clients);
    let channel = clients
        .iter()
        .find(|c| c.id == from)
        .and_then(|c| c.channel.clone());
    // Logged under the clients lock and before delivery, so the log has the
    // delivery order and holds every frame a client has seen.
    if config.log_frames {
        lock(&shared.log).push(LoggedFrame { time_s: t, frame });
    }
    for c in clients.iter_mut() {
        if c.id == from {
            // Anything after rawmode proves the client read its `< ok >`.
            c.ready = c.ready.map(|r| r.min(now));
            continue;
        }
        if c.channel != channel || c.ready.is_none_or(|r| r > now) {
            continue;
        }
        match c.tx.try_send(msg.clone()) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    drop(clients);
}
