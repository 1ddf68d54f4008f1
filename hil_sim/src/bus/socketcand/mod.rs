//! The socketcand TCP protocol (raw mode), as python-can 4.6's
//! `socketcand` interface speaks it, measured against its source:
//!
//! 1. server: `< hi >`
//! 2. client: `< open CHANNEL >`, server: `< ok >`
//! 3. client: `< rawmode >`, server: `< ok >`
//! 4. server → client: `< frame ID SEC.USEC HEXDATA >` (3 hex digits for a
//!    standard ID, data as contiguous hex, an empty frame has two spaces
//!    before `>`); client → server: `< send ID DLC b b ... >` (bytes in
//!    lowercase, unpadded hex), several per TCP read.
//!
//! No newlines anywhere. python-can compares the `< hi >` and `< ok >` replies
//! exactly, each read on its own, so nothing may follow an `< ok >` in the
//! same TCP segment: the server sends no frame to a client until it is
//! ready ([`server::ServerConfig::ready_delay_ms`]).
//!
//! ```
//! use hil_sim::bus::socketcand::{format_frame, parse_send};
//! use firmware::wire::CanFrame;
//! let f = CanFrame::try_new(0x110, &[0xde, 0xad]).unwrap();
//! assert_eq!(format_frame(&f, 12, 34), "< frame 110 12.000034 DEAD >");
//! assert_eq!(format_frame(&CanFrame::try_new(0x7, &[]).unwrap(), 0, 0), "< frame 007 0.000000  >");
//! assert_eq!(parse_send("send 110 2 de ad").unwrap(), f);
//! assert!(parse_send("send 110 3 de ad").is_err());
//! ```

pub mod client;
pub mod server;

pub use client::Client;

use anyhow::{bail, ensure, Context, Result};
use firmware::wire::CanFrame;

/// `< frame ID SEC.USEC HEXDATA >` for a frame received at `sec.usec`.
pub fn format_frame(frame: &CanFrame, sec: u64, usec: u32) -> String {
    let mut s = format!("< frame {:03X} {sec}.{usec:06} ", frame.raw_id());
    for b in frame.data() {
        s.push_str(&format!("{b:02X}"));
    }
    s.push_str(" >");
    s
}

/// `< send ID DLC b ... >` for a frame to send (python-can's spelling).
///
/// ```
/// let f = firmware::wire::CanFrame::try_new(0x100, &[1, 0xab]).unwrap();
/// assert_eq!(hil_sim::bus::socketcand::format_send(&f), "< send 100 2 1 ab >");
/// ```
pub fn format_send(frame: &CanFrame) -> String {
    let mut s = format!("< send {:03X} {:X}", frame.raw_id(), frame.data().len());
    for b in frame.data() {
        s.push_str(&format!(" {b:x}"));
    }
    s.push_str(" >");
    s
}

/// Parse the body of a `< send ID DLC b ... >` command (without `<`/`>`).
/// Only standard (11-bit) data frames of up to 8 bytes are accepted.
pub fn parse_send(body: &str) -> Result<CanFrame> {
    let mut tokens = body.split_ascii_whitespace();
    ensure!(tokens.next() == Some("send"), "not a send command");
    let id = tokens.next().context("send: no identifier")?;
    ensure!(
        id.len() <= 3,
        "send: identifier `{id}`: only 11-bit standard identifiers (3 hex digits) are supported"
    );
    let id = u16::from_str_radix(id, 16).with_context(|| format!("send: identifier `{id}`"))?;
    let dlc = tokens.next().context("send: no DLC")?;
    let dlc = u8::from_str_radix(dlc, 16).with_context(|| format!("send: DLC `{dlc}`"))?;
    ensure!(dlc <= 8, "send: DLC {dlc} above 8");
    let mut data = [0u8; 8];
    let mut n = 0usize;
    for t in tokens {
        ensure!(n < usize::from(dlc), "send: more data bytes than DLC {dlc}");
        ensure!(t.len() <= 2, "send: data byte `{t}`");
        data[n] = u8::from_str_radix(t, 16).with_context(|| format!("send: data byte `{t}`"))?;
        n += 1;
    }
    ensure!(n == usize::from(dlc), "send: {n} data bytes for DLC {dlc}");
    CanFrame::try_new(id, &data[..n]).map_err(|e| anyhow::anyhow!("send: {e:?}"))
}

/// Parse the body of a `< frame ID SEC.USEC HEXDATA >` message: the frame
/// and its time stamp in seconds.
///
/// ```
/// use hil_sim::bus::socketcand::parse_frame;
/// let (f, t) = parse_frame("frame 110 1.500000 0102").unwrap();
/// assert_eq!((f.raw_id(), f.data(), t), (0x110, &[1u8, 2][..], 1.5));
/// let (f, _) = parse_frame("frame 007 0.000000 ").unwrap();
/// assert!(f.data().is_empty());
/// ```
pub fn parse_frame(body: &str) -> Result<(CanFrame, f64)> {
    let rest = body.strip_prefix("frame ").context("not a frame message")?;
    let mut parts = rest.splitn(3, ' ');
    let id = parts.next().unwrap_or("");
    ensure!(
        id.len() == 3,
        "frame: identifier `{id}` is not a standard one"
    );
    let id = u16::from_str_radix(id, 16).with_context(|| format!("frame: identifier `{id}`"))?;
    let ts = parts.next().context("frame: no time stamp")?;
    let ts: f64 = ts
        .parse()
        .with_context(|| format!("frame: time stamp `{ts}`"))?;
    let hex = parts.next().unwrap_or("").trim();
    ensure!(hex.len() % 2 == 0 && hex.len() <= 16, "frame: data `{hex}`");
    let mut data = [0u8; 8];
    for (i, pair) in hex.as_bytes().chunks(2).enumerate() {
        let s = std::str::from_utf8(pair).context("frame: data")?;
        data[i] = u8::from_str_radix(s, 16).with_context(|| format!("frame: data `{hex}`"))?;
    }
    let frame =
        CanFrame::try_new(id, &data[..hex.len() / 2]).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok((frame, ts))
}

/// Splits a byte stream into `< ... >` messages, bounding their length.
///
/// ```
/// use hil_sim::bus::socketcand::Splitter;
/// let mut s = Splitter::new(64);
/// s.push(b"< hi >< ok");
/// assert_eq!(s.next_message().unwrap().as_deref(), Some("hi"));
/// assert_eq!(s.next_message().unwrap(), None);
/// s.push(b" >");
/// assert_eq!(s.next_message().unwrap().as_deref(), Some("ok"));
/// s.push(&[b'x'; 100]);
/// assert!(s.next_message().is_err()); // over the bound: an error, the junk dropped
/// assert_eq!(s.next_message().unwrap(), None);
/// ```
#[derive(Debug, Clone)]
pub struct Splitter {
    buf: Vec<u8>,
    max: usize,
}

impl Splitter {
    /// A splitter for messages of at most `max` bytes.
    pub fn new(max: usize) -> Self {
        Self {
            buf: Vec::new(),
            max: max.max(4),
        }
    }

    /// Append received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete message's body (trimmed, without `<` and `>`);
    /// `Ok(None)` when none is complete; an error (after dropping the bad
    /// bytes) for text outside `< >`, a message over the bound or non-ASCII.
    pub fn next_message(&mut self) -> Result<Option<String>> {
        let Some(start) = self.buf.iter().position(|&b| !b.is_ascii_whitespace()) else {
            self.buf.clear();
            return Ok(None);
        };
        if self.buf[start] != b'<' {
            let junk = self
                .buf
                .iter()
                .position(|&b| b == b'<')
                .unwrap_or(self.buf.len());
            self.buf.drain(..junk);
            bail!("text outside `< >`");
        }
        match self.buf.iter().position(|&b| b == b'>') {
            Some(end) if end - start < self.max => {
                let body: Vec<u8> = self.buf[start + 1..end].to_vec();
                self.buf.drain(..=end);
                let body = String::from_utf8(body).ok().filter(|s| s.is_ascii());
                let body = body.context("non-ASCII message")?;
                if body.contains('<') {
                    bail!("`<` inside a message");
                }
                Ok(Some(body.trim().to_string()))
            }
            Some(end) => {
                self.buf.drain(..=end);
                bail!("message longer than {} bytes", self.max)
            }
            None if self.buf.len() - start >= self.max => {
                self.buf.clear();
                bail!("message longer than {} bytes", self.max)
            }
            None => Ok(None),
        }
    }
}
