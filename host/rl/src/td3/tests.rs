//! Tests of the learner as a whole: learning, smoothness, resume, threads.

use headway_io::events::Event;
use headway_sim::leaders::noise::LeaderNoiseConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::adam::AdamConfig;
use crate::env::{CarFollowingEnv, EnvConfig, EpisodeStats, Obs};

/// A 30 s sinusoidal leader around 15 m/s, the follower 30 m behind at 15 m/s.
fn sine_event() -> Event {
    let n = 301;
    let vl: Vec<f64> = (0..n)
        .map(|i| 15.0 + 3.0 * (i as f64 * 0.1 * 0.4).sin())
        .collect();
    Event {
        id: "sine".into(),
        dt: 0.1,
        gap_m: vec![30.0; n],
        follower_speed_mps: vec![15.0; n],
        relative_speed_mps: vl.iter().map(|v| v - 15.0).collect(),
        leader_speed_mps: vl,
    }
}

fn tiny_cfg(seed: u64) -> Td3Config {
    Td3Config {
        seed,
        learning_starts: 600,
        batch_size: 32,
        buffer_size: 100_000,
        actor_hidden: vec![16, 16],
        critic_hidden: vec![32, 32],
        actor_adam: AdamConfig {
            lr: 1e-3,
            ..AdamConfig::default()
        },
        critic_adam: AdamConfig {
            lr: 1e-3,
            ..AdamConfig::default()
        },
        env: EnvConfig {
            time_gaps_s: vec![1.5],
            ..EnvConfig::default()
        },
        ..Td3Config::default()
    }
}

/// Return of a uniformly random policy on the scenario (mean of 5 seeds).
fn random_return(env: &mut CarFollowingEnv) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let r = &env.config().reward.clone();
    let mut total = 0.0;
    for _ in 0..5 {
        env.reset_to(0, 1.5);
        let mut st = EpisodeStats::new();
        loop {
            let s = env.step(rng.random_range(r.accel_min_mps2..=r.accel_max_mps2));
            st.add(&s);
            if s.terminated || s.truncated {
                break;
            }
        }
        total += st.reward;
    }
    total / 5.0
}

/// What one smoke run of [`tiny_cfg`]`(seed)` shows: the critic loss of
/// its first and last episodes with updates, and the trained and random
/// policies' returns.
#[derive(Debug)]
struct SmokeRun {
    seed: u64,
    first_critic_loss: f64,
    last_critic_loss: f64,
    trained_return: f64,
    random_return: f64,
}

impl SmokeRun {
    /// 3000 environment steps of the sine-leader scenario (on one
    /// thread: the same bits as two, and no spinning on a busy machine).
    fn train(seed: u64) -> Self {
        let cfg = Td3Config {
            parallel_critics: false,
            ..tiny_cfg(seed)
        };
        let mut env = CarFollowingEnv::new(vec![sine_event()], cfg.env.clone()).unwrap();
        let mut td3 = Td3::new(cfg.clone()).unwrap();
        let mut losses = Vec::new();
        while td3.env_steps < 3_000 {
            let log = td3.run_episode(&mut env);
            if log.critic_loss.is_finite() {
                losses.push(log.critic_loss);
            }
        }
        assert!(
            losses.len() >= 4,
            "seed {seed}: {} episodes with updates",
            losses.len()
        );
        let trained = evaluate(&td3.actor, env.events(), &cfg.env, &[1.5], None).unwrap();
        Self {
            seed,
            first_critic_loss: losses[0],
            last_critic_loss: losses[losses.len() - 1],
            trained_return: trained.mean_reward.expect("evaluate measures the reward"),
            random_return: random_return(&mut env),
        }
    }

    /// The critic loss fell and the trained policy beats the random one.
    fn learned(&self) -> bool {
        self.last_critic_loss < self.first_critic_loss && self.trained_return > self.random_return
    }
}

#[test]
fn smoke_training_beats_random_and_critic_loss_falls_on_most_seeds() {
    // A smoke test checks that learning happens, not that every seed
    // escapes: a 16-16 actor can settle at a constant, worse-than-random
    // command (seed 5 did, before the jerk exponent became 1). So the
    // majority of three seeds must learn.
    let runs: Vec<SmokeRun> = (1..=3).map(SmokeRun::train).collect();
    for run in &runs {
        eprintln!("seed {}: {run:?}, learned {}", run.seed, run.learned());
    }
    let learned = runs.iter().filter(|r| r.learned()).count();
    assert!(learned >= 2, "{learned} of 3 seeds learned: {runs:#?}");
}

/// Mean |π(s) - π(s')| (m/s²) of `td3`'s actor over its replay buffer.
fn mean_command_change(td3: &Td3) -> f64 {
    let n = td3.buffer.len();
    let at = |v: &[f32], j: usize| -> [f64; OBS_DIM] {
        std::array::from_fn(|i| f64::from(v[j * OBS_DIM + i]))
    };
    (0..n)
        .map(|j| {
            (td3.actor.act(&at(&td3.buffer.obs, j)) - td3.actor.act(&at(&td3.buffer.next_obs, j)))
                .abs()
        })
        .sum::<f64>()
        / n as f64
}

#[test]
fn temporal_smoothness_term_shrinks_the_command_change_along_transitions() {
    // The same buffer and seed, CAPS's temporal weight 0 or 5. The
    // buffer pairs unrelated states (s' far from s) with zero reward, so
    // the Q term gives the actor no reason to change and the weighted
    // actor must flatten its command across each pair.
    let train = |weight: f32| {
        let mut cfg = tiny_cfg(2);
        cfg.smoothness = SmoothnessConfig {
            temporal_weight: weight,
            spatial_weight: 0.0,
            ..SmoothnessConfig::default()
        };
        let mut td3 = Td3::new(cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let state = |rng: &mut ChaCha8Rng| Obs {
            speed_mps: rng.random_range(0.0..25.0),
            rel_speed_mps: rng.random_range(-5.0..5.0),
            gap_m: rng.random_range(2.0..80.0),
            time_gap_s: 1.5,
        };
        for _ in 0..2_000 {
            let (s0, s1) = (state(&mut rng), state(&mut rng));
            let a: f32 = rng.random_range(-1.0..=1.0);
            td3.buffer.push(&s0, a, 0.0, &s1, false);
        }
        let before = mean_command_change(&td3);
        let mut smooth = None;
        for _ in 0..200 {
            smooth = td3.update().smoothness.or(smooth);
        }
        (before, mean_command_change(&td3), smooth)
    };
    let (b0, plain, none) = train(0.0);
    let (b1, smooth, value) = train(5.0);
    eprintln!("mean |π(s) - π(s')|: {b1:.4} before, {plain:.4} plain, {smooth:.4} smoothed");
    assert_eq!(b0, b1, "same initial actor");
    assert_eq!(none, None, "weight 0 reports no smoothness term");
    assert!(value.is_some_and(|v| v > 0.0 && v.is_finite()));
    assert!(
        smooth < 0.5 * plain && smooth < 0.5 * b1,
        "mean |π(s) - π(s')| (m/s²): {smooth:.4} with λ_T = 5, {plain:.4} without, {b1:.4} before"
    );
}

#[test]
fn noisy_evaluation_repeats_and_differs_from_the_clean_one() {
    let cfg = tiny_cfg(4);
    let td3 = Td3::new(cfg.clone()).unwrap();
    let ev = [sine_event()];
    let noise = LeaderNoiseConfig::default();
    let with = |seed| {
        evaluate(
            &td3.actor,
            &ev,
            &cfg.env,
            &[1.0, 2.0],
            Some(EvalNoise {
                noise: &noise,
                seed,
            }),
        )
        .unwrap()
    };
    let clean = evaluate(&td3.actor, &ev, &cfg.env, &[1.0, 2.0], None).unwrap();
    assert_eq!(with(3), with(3));
    assert_ne!(with(3), clean);
    assert_ne!(with(3), with(4));
}

#[test]
fn same_seed_same_weights_and_resume_is_exact() {
    let mut cfg = tiny_cfg(3);
    cfg.learning_starts = 200;
    cfg.batch_size = 16;
    cfg.actor_hidden = vec![8];
    cfg.critic_hidden = vec![16];
    let ev = vec![sine_event()];
    let run = |episodes: u64, from: Option<Td3>| {
        let mut env = CarFollowingEnv::new(ev.clone(), cfg.env.clone()).unwrap();
        let mut t = from.unwrap_or_else(|| Td3::new(cfg.clone()).unwrap());
        while t.episodes < episodes {
            t.run_episode(&mut env);
        }
        t
    };
    let a = run(2, None);
    let b = run(2, None);
    assert_eq!(a.actor, b.actor);
    assert_eq!(a.q1.net.params, b.q1.net.params);
    // Single-thread mode gives the same bytes as the two-thread critics.
    let mut serial = Td3::new(Td3Config {
        parallel_critics: false,
        ..cfg.clone()
    })
    .unwrap();
    let mut env = CarFollowingEnv::new(ev.clone(), cfg.env.clone()).unwrap();
    while serial.episodes < 2 {
        serial.run_episode(&mut env);
    }
    assert_eq!(serial.actor, a.actor);
    assert_eq!(serial.q2.net.params, a.q2.net.params);
    assert_eq!(serial.q2.target.params, a.q2.target.params);
    let c = Td3::new(Td3Config {
        seed: 4,
        ..cfg.clone()
    })
    .unwrap();
    assert_ne!(a.actor.net.params, c.actor.net.params);
    // Checkpoint after 1 episode (through JSON and bytes), resume to 2.
    let one = run(1, None);
    let json = serde_json::to_string(&one.checkpoint()).unwrap();
    let buf = ReplayBuffer::from_bytes(&one.buffer.to_bytes(), "replay.bin").unwrap();
    assert_eq!(buf, one.buffer);
    let resumed = Td3::from_checkpoint(serde_json::from_str(&json).unwrap(), buf).unwrap();
    let two = run(2, Some(resumed));
    assert_eq!(two.actor, a.actor);
    assert_eq!(two.q2.target.params, a.q2.target.params);
}

/// A learner on `cfg` with 300 random transitions, after `updates`
/// updates inside [`Td3::with_parallel_critics`], and their losses.
fn updated(cfg: &Td3Config, updates: usize) -> (Td3, Vec<Losses>) {
    let mut t = Td3::new(cfg.clone()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..300 {
        let o = Obs {
            speed_mps: rng.random_range(0.0..25.0),
            rel_speed_mps: rng.random_range(-5.0..5.0),
            gap_m: rng.random_range(1.0..80.0),
            time_gap_s: 1.5,
        };
        let n = Obs {
            gap_m: o.gap_m + rng.random_range(-1.0..1.0),
            ..o
        };
        let a: f32 = rng.random_range(-1.0..1.0);
        t.buffer.push(&o, a, rng.random_range(-1.0..1.0), &n, false);
    }
    let losses = t.with_parallel_critics(|t| (0..updates).map(|_| t.update()).collect());
    (t, losses)
}

#[test]
fn half_batches_and_row_blocks_on_the_worker_keep_one_thread_and_two_identical() {
    // A 256-256 actor at batch 65 reaches ROW_SPLIT_MIN_MACS (π'(s')
    // in two row blocks, the second on the worker); 16-16 at batch 33
    // does not. Both batches are odd: the halves differ in size.
    for (actor, batch, splits) in [(vec![256, 256], 65, true), (vec![16, 16], 33, false)] {
        let base = Td3Config {
            actor_hidden: actor,
            critic_hidden: vec![32],
            batch_size: batch,
            learning_starts: 0,
            ..tiny_cfg(5)
        };
        assert_eq!(Td3::new(base.clone()).unwrap().splits_actor_rows(), splits);
        for caps in [false, true] {
            let mut cfg = base.clone();
            if !caps {
                cfg.smoothness.temporal_weight = 0.0;
                cfg.smoothness.spatial_weight = 0.0;
            }
            let case = format!("batch {batch}, caps {caps}");
            for halves in [false, true] {
                let cfg = Td3Config {
                    actor_half_batches: halves,
                    ..cfg.clone()
                };
                let (two, l_two) = updated(&cfg, 6);
                let (one, l_one) = updated(
                    &Td3Config {
                        parallel_critics: false,
                        ..cfg.clone()
                    },
                    6,
                );
                assert_eq!(l_one, l_two, "{case}, halves {halves}");
                assert_eq!(one.actor, two.actor, "{case}, halves {halves}");
                assert_eq!(one.actor_target, two.actor_target);
                assert_eq!((&one.q1.net, &one.q2.net), (&two.q1.net, &two.q2.net));
                assert_eq!(l_two[1].smoothness.is_some(), caps);
            }
            // Half batches sum the same gradient in another order:
            // other bits, the same weights to rounding.
            let (whole, _) = updated(&cfg, 6);
            let (halves, _) = updated(
                &Td3Config {
                    actor_half_batches: true,
                    ..cfg.clone()
                },
                6,
            );
            let (w, h) = (&whole.actor.net.params, &halves.actor.net.params);
            assert_ne!(w, h, "{case}: the halves were not taken");
            let worst = w
                .iter()
                .zip(h)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "{case}: weights differ by {worst}");
        }
    }
}

/// Mean |π(s) − a_ref(s)| in m/s² over a grid of states.
fn distance_to_law(t: &Td3, law: &headway_sim::models::cth::CthParams) -> f64 {
    let mut sum = 0.0;
    let mut n = 0.0;
    for v in [5.0, 12.0, 20.0] {
        for dv in [-2.0, 0.0, 2.0] {
            for s in [15.0, 30.0, 60.0] {
                let a = t.actor.act(&[v, dv, s, 1.5]);
                sum += (a - headway_sim::models::cth::cth_accel(law, v, dv, s, 1.5)).abs();
                n += 1.0;
            }
        }
    }
    sum / n
}

/// With the behaviour prior on, the actor's updates pull it to the
/// reference law; without it, the same updates leave it where the critic
/// leads (same seed, same transitions).
#[test]
fn the_behaviour_prior_pulls_the_actor_to_the_reference_law() {
    let run = |weight: f32| {
        let mut cfg = tiny_cfg(5);
        cfg.reference.weight = weight;
        cfg.smoothness = crate::caps::SmoothnessConfig {
            temporal_weight: 0.0,
            spatial_weight: 0.0,
            ..Default::default()
        };
        let mut t = Td3::new(cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let o = Obs {
                speed_mps: rng.random_range(0.0..25.0),
                rel_speed_mps: rng.random_range(-3.0..3.0),
                gap_m: rng.random_range(5.0..80.0),
                time_gap_s: 1.5,
            };
            t.buffer.push(
                &o,
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                &o,
                false,
            );
        }
        let before = distance_to_law(&t, &t.cfg.reference.law);
        let mut reference = None;
        for _ in 0..1500 {
            let l = t.update();
            reference = l.reference.or(reference);
        }
        (before, distance_to_law(&t, &t.cfg.reference.law), reference)
    };
    let (before, with_prior, value) = run(50.0);
    let (_, without, none) = run(0.0);
    assert!(value.is_some() && none.is_none());
    assert!(
        with_prior < 0.25 * before,
        "{before:.3} -> {with_prior:.3} m/s²"
    );
    assert!(
        with_prior < 0.5 * without,
        "prior {with_prior:.3}, none {without:.3} m/s²"
    );
}
