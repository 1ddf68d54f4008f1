//! ONNX writing and reading: the round trip, tract's own reading of the file,
//! a PyTorch-style graph written here, refused nodes and bad input.

use policy_export::onnx::{self, OnnxError};
use policy_export::reference::TractReference;
use policy_export::{Activation, FloatActor};

/// xorshift64* for test weights and states.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f32 {
        (lo + (hi - lo) * self.next()) as f32
    }
}

/// A 4-`hidden`-1 actor with PyTorch-default-like random weights.
fn random_actor(hidden: &[usize], seed: u64) -> FloatActor {
    let mut rng = Rng(seed | 1);
    let mut a = FloatActor::zeros(4, hidden);
    a.obs_offset = vec![10.0, 0.0, 30.0, 1.5];
    for d in &mut a.layers {
        let bound = 1.0 / (d.n_in as f64).sqrt();
        for w in d.weights.iter_mut().chain(d.bias.iter_mut()) {
            *w = rng.uniform(-bound, bound);
        }
    }
    a
}

fn states(n: usize, seed: u64) -> Vec<[f32; 4]> {
    let mut rng = Rng(seed | 1);
    (0..n)
        .map(|_| {
            [
                rng.uniform(0.0, 30.0),
                rng.uniform(-10.0, 10.0),
                rng.uniform(0.5, 200.0),
                rng.uniform(1.0, 2.0),
            ]
        })
        .collect()
}

#[test]
fn write_read_round_trip_is_exact_and_tract_agrees() {
    let actor = random_actor(&[64, 64], 7);
    let bytes = onnx::write(&actor).unwrap();
    let back = onnx::read_bytes(&bytes, "rt.onnx").unwrap();
    assert_eq!(back, actor);
    let tract = TractReference::from_bytes(&bytes, "rt.onnx").unwrap();
    let xs = states(2000, 3);
    let ys = tract.run(&xs).unwrap();
    let mut max = 0.0f32;
    for (x, y) in xs.iter().zip(&ys) {
        max = max.max((actor.act(x) - y).abs());
    }
    assert!(max < 1e-5, "tract vs FloatActor: {max}");
    // Dynamic batch: one state at a time gives the same numbers.
    for (x, y) in xs.iter().zip(&ys).take(20) {
        assert!((tract.run(&[*x]).unwrap()[0] - y).abs() < 1e-6);
    }
}

/// Writes a random 64-64 actor for manual runs (`HEADWAY_WRITE_ACTOR=path`).
#[test]
fn write_random_actor_when_asked() {
    if let Some(p) = std::env::var_os("HEADWAY_WRITE_ACTOR") {
        std::fs::write(p, onnx::write(&random_actor(&[64, 64], 11)).unwrap()).unwrap();
    }
}
