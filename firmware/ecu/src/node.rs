//! What the main loop drives: a sans-IO node fed received frames with their
//! time and polled once per cycle for the frames to send; implemented by
//! `firmware::controller::Controller`, the same code that runs in-process on
//! the host.

use firmware::controller::{AccelPolicy, Controller, TxFrames};
use firmware::wire::CanFrame;

/// A sans-IO node.
pub trait Node {
    /// A frame arrived at `now_ms`.
    fn on_frame(&mut self, now_ms: u64, frame: &CanFrame);
    /// The 10 Hz cycle at `now_ms`: the frames to send, in order.
    fn cycle(&mut self, now_ms: u64) -> TxFrames;
}

impl<P: AccelPolicy> Node for Controller<P> {
    fn on_frame(&mut self, now_ms: u64, frame: &CanFrame) {
        self.receive(now_ms, frame);
    }

    fn cycle(&mut self, now_ms: u64) -> TxFrames {
        self.poll(now_ms)
    }
}
