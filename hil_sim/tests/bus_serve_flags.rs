//! `hil-sim bus serve` refuses limits the bus cannot work with, naming the flag.

use std::process::{Command, Stdio};

#[test]
fn bus_serve_refuses_zero_clients_or_a_zero_queue() {
    for (flag, value) in [("--max-clients", "0"), ("--queue-frames", "0")] {
        let out = Command::new(env!("CARGO_BIN_EXE_hil-sim"))
            .args(["bus", "serve", "--listen", "127.0.0.1:0", flag, value])
            .stdout(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flag} {value} accepted");
        assert!(err.contains(&format!("{flag} {value}")), "{err}");
    }
}
