//! TD3 benchmarks (filled in below).
fn main() {}
