//! Science benchmarks (criterion): IDM platoon throughput in vehicle-steps
//! per second on the paper's size (100 followers, 900 s at 10 Hz).
//!
//! Run: `cargo bench -p host --bench science`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use host::leaders::Leader;
use host::models::idm::{Idm, IdmParams};
use host::sim::platoon::{simulate, PlatoonConfig};

/// Followers in the paper's platoon (spec §5).
const FOLLOWERS: usize = 100;
/// Simulated time, s (spec §4: 900 s).
const DURATION_S: f64 = 900.0;
/// Time step, s (spec §1).
const DT: f64 = 0.1;

/// A deterministic OU-like leader: target speeds on the 5 km/h grid held
/// 20-60 s (two full stops), approached as `v += θ(v* - v)ΔT` with the
/// acceleration clipped to [-3, 1.5] m/s² (spec §4, without the noise).
fn leader() -> Leader {
    let levels_kmh = [
        30.0, 60.0, 0.0, 45.0, 90.0, 20.0, 75.0, 0.0, 50.0, 85.0, 10.0, 65.0, 35.0, 80.0, 5.0,
        55.0, 25.0, 70.0, 40.0, 15.0,
    ];
    let holds_s = [
        45.0, 30.0, 25.0, 50.0, 60.0, 35.0, 40.0, 20.0, 55.0, 45.0, 30.0, 50.0, 40.0, 35.0, 25.0,
        60.0,
    ];
    let steps = (DURATION_S / DT).round() as usize + 1;
    let (theta, a_min, a_max) = (0.2, -3.0, 1.5);
    let mut speed = Vec::with_capacity(steps);
    let mut accel = Vec::with_capacity(steps);
    let (mut v, mut level, mut next_change) = (0.0f64, 0usize, holds_s[0]);
    for i in 0..steps {
        let t = i as f64 * DT;
        if t >= next_change {
            level += 1;
            next_change += holds_s[level % holds_s.len()];
        }
        let target = levels_kmh[level % levels_kmh.len()] / 3.6;
        let a = if i == 0 {
            0.0
        } else {
            (theta * (target - v)).clamp(a_min, a_max)
        };
        v = (v + a * DT).clamp(0.0, 25.0);
        speed.push(v);
        accel.push(a);
    }
    Leader {
        dt: DT,
        speed_mps: speed,
        accel_mps2: accel,
    }
}

fn idm_platoon(c: &mut Criterion) {
    let leader = leader();
    let cfg = PlatoonConfig::uniform(FOLLOWERS, 1.5, 1);
    let vehicle_steps = (FOLLOWERS * (leader.steps() - 1)) as u64;
    let mut g = c.benchmark_group("idm_platoon");
    g.throughput(Throughput::Elements(vehicle_steps));
    g.sample_size(20);
    g.bench_function("100_followers_900s_10hz", |b| {
        let mut idm = Idm::new(IdmParams::default()).expect("spec IDM parameters are valid");
        b.iter(|| {
            let run = simulate(&cfg, &leader, &mut [&mut idm]).expect("valid platoon");
            assert!(run.collisions.is_empty());
            run
        })
    });
    g.finish();
}

criterion_group!(benches, idm_platoon);
criterion_main!(benches);
