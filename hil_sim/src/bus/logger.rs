//! A bus logger: one more node on a bus that records every frame it
//! receives, with its receive time, on a thread of its own. On a bus with no
//! server of ours to log (SocketCAN: `vcan0`, `can0`) it is what writes
//! `bus.log`; it sees every other node's frames, as `candump` does.
//!
//! ```
//! use headway_hil::bus::{logger::BusLogger, socketcand::{server::{BusServer, ServerConfig}, Client}, CanBus};
//! use std::time::Duration;
//! let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default())?;
//! let addr = server.addr().to_string();
//! let logger = BusLogger::spawn(Box::new(Client::connect(&addr, "vcan0", Duration::from_secs(2))?))?;
//! let mut node = Client::connect(&addr, "vcan0", Duration::from_secs(2))?;
//! server.wait_ready(2, Duration::from_secs(2))?;
//! node.send(&headway_firmware::wire::CanFrame::try_new(0x110, &[1, 2]).unwrap())?;
//! std::thread::sleep(Duration::from_millis(100));
//! let log = logger.stop()?;
//! assert_eq!(log.len(), 1);
//! assert_eq!(log[0].frame.data(), &[1, 2]);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};

use crate::bus::socketcand::server::LoggedFrame;
use crate::bus::CanBus;

/// How long one receive waits before the logger checks its stop flag.
const POLL: Duration = Duration::from_millis(10);

/// A logger running on its own thread; [`BusLogger::stop`] returns the log.
pub struct BusLogger {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<Vec<LoggedFrame>>>>,
}

impl BusLogger {
    /// Start logging what `bus` receives.
    pub fn spawn(mut bus: Box<dyn CanBus>) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("bus-logger".into())
            .spawn(move || {
                let mut log = Vec::new();
                loop {
                    let stopping = flag.load(Ordering::Relaxed);
                    // Once stopping, take what is queued without waiting.
                    let wait = if stopping { Duration::ZERO } else { POLL };
                    match bus.recv(wait)? {
                        Some(frame) => log.push(LoggedFrame {
                            time_s: SystemTime::now()
                                .duration_since(UNIX_EPOCH)
                                .map_or(0.0, |d| d.as_secs_f64()),
                            frame,
                        }),
                        None if stopping => return Ok(log),
                        None => {}
                    }
                }
            })
            .context("spawn the bus logger thread")?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Stop (after taking the frames already received) and return the log
    /// in receive order, or the bus error that ended it.
    pub fn stop(mut self) -> Result<Vec<LoggedFrame>> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the bus logger thread panicked"))?,
            None => Ok(Vec::new()),
        }
    }
}

impl Drop for BusLogger {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
