//! A random search over the reference law's wider family for the smoothest
//! law that meets every line of the characterisation (`docs/science.md`
//! §9.10).
//!
//! The bound of [`crate::jerk_bound`] covers linear followers. The family
//! searched here adds what a linear follower cannot have: a second
//! relative-speed gain for closing in, a leader-speed prefilter with a dead
//! band (small, fast leader motion is dropped, large motion passes), the
//! clamps and the factor `max(1, S*/S)` of the law, and a command lag
//! ([`CthParams`]). Each candidate follows the *selection* events (the
//! validation set, with the training's leader noise) at each T; for each objective (the mean |jerk| over
//! IDM's at one T, or the largest of those ratios over every T) the
//! candidates are characterised in ascending order of it until one meets
//! every line of [`crate::characterize`]. That one is the objective's pick.
//! The selection never reads the test events; the caller measures the
//! picks on them.

use anyhow::{ensure, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::eval::mean_abs_jerk_from;
use crate::leaders::noise::LeaderNoiseConfig;
use crate::leaders::Event;
use crate::models::cth::{Cth, CthParams, STEP_S};
use crate::models::idm::{Idm, IdmParams};
use crate::models::CarFollowingModel;
use crate::platoon::simulate_events;

/// What to search (`docs/science.md` §9.10).
///
/// ```
/// let c = headway_sim::law_search::LawSearchConfig::default();
/// assert_eq!((c.samples, c.time_gaps_s.len()), (2000, 3));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LawSearchConfig {
    /// Candidates drawn besides the law's defaults (candidate 0).
    pub samples: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// The time gaps T, s, each candidate follows the selection events at.
    pub time_gaps_s: Vec<f64>,
    /// The leader noise of the selection events (`docs/science.md` §4: the
    /// training's, which brings the smoothed leaders' jerk near the test
    /// leaders'), drawn once per event in order.
    pub leader_noise: LeaderNoiseConfig,
    /// Seed of the leader noise (its own, so that searches with different
    /// `seed`s pick on the same selection events).
    pub noise_seed: u64,
    /// Per objective, how many candidates are characterised, in ascending
    /// order of it, before the objective is reported without a pick
    /// (`None`: all of them).
    pub max_characterized: Option<usize>,
}

impl Default for LawSearchConfig {
    fn default() -> Self {
        Self {
            samples: 2000,
            seed: 7,
            time_gaps_s: vec![1.0, 1.5, 2.0],
            leader_noise: LeaderNoiseConfig::default(),
            noise_seed: 1,
            max_characterized: None,
        }
    }
}

/// One candidate law and its mean |jerk| on the selection events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The law.
    pub params: CthParams,
    /// Mean |jerk| at each T of the config, m/s³; `None` when the law
    /// collides on a selection event at some T.
    pub mean_abs_jerk: Option<Vec<f64>>,
    /// Whether it meets every line of the characterisation; `None`: not
    /// characterised (no objective reached it before its pick).
    pub meets_every_line: Option<bool>,
}

/// The smoothest candidate for one objective that meets every line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pick {
    /// What was minimised: `T = 1 s` (that T's jerk over IDM's) or `every T`
    /// (the largest of those ratios).
    pub objective: String,
    /// Index into [`LawSearch::candidates`]; `None`: none of those
    /// characterised meets every line.
    pub candidate: Option<usize>,
    /// Candidates characterised for this objective, the pick included.
    pub characterized: usize,
    /// The pick's mean |jerk| over IDM's at each T on the selection events.
    pub selection_ratio: Option<Vec<f64>>,
}

/// The search's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSearch {
    /// The config searched with.
    pub config: LawSearchConfig,
    /// IDM's (the spec's set) mean |jerk| at each T on the selection events, m/s³.
    pub idm_mean_abs_jerk: Vec<f64>,
    /// Candidate 0 is the law's defaults; the rest as drawn.
    pub candidates: Vec<Candidate>,
    /// One per T, then `every T`.
    pub picks: Vec<Pick>,
}

/// A dead band wider than any deviation of a leader's speed from its
/// low-pass, m/s: the prefilter is the low-pass alone.
pub const LOW_PASS_ALONE_MPS: f64 = 100.0;

/// Draw one law of the family (`docs/science.md` §9.10): k_S log-uniform
/// in [0.03, 0.5] 1/s², k_V in [0.5, 1.5], a closing gain in [0.7, 2] or
/// none, α in [0.1, 1] or 1, and a prefilter with τ in [0.1, 3] s and δ in
/// [0, 2] m/s or [`LOW_PASS_ALONE_MPS`], or none.
///
/// ```
/// use rand::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// for _ in 0..100 {
///     let p = headway_sim::law_search::draw_law(&mut rng);
///     p.validate().unwrap();
///     assert!((0.03..=0.5).contains(&p.gap_gain_per_s2));
/// }
/// ```
pub fn draw_law(rng: &mut impl Rng) -> CthParams {
    let gap_gain_per_s2 = 10f64.powf(rng.random_range(0.03f64.log10()..=0.5f64.log10()));
    let rel_speed_gain = rng.random_range(0.5..=1.5);
    let closing_rel_speed_gain = rng.random_bool(0.7).then(|| rng.random_range(0.7..=2.0));
    let smoothing = if rng.random_bool(0.3) {
        1.0
    } else {
        rng.random_range(0.1..=1.0)
    };
    let (leader_filter_s, leader_deadband_mps) = if rng.random_bool(0.3) {
        (0.0, 0.0)
    } else {
        let tau = rng.random_range(0.1..=3.0);
        let delta = if rng.random_bool(0.3) {
            LOW_PASS_ALONE_MPS
        } else {
            rng.random_range(0.0..=2.0)
        };
        (tau, delta)
    };
    CthParams {
        gap_gain_per_s2,
        rel_speed_gain,
        closing_rel_speed_gain,
        smoothing,
        leader_filter_s,
        leader_deadband_mps,
        ..CthParams::default()
    }
}

/// Mean |jerk| of a fresh model from `model` following `events` at each
/// of `time_gaps_s`, m/s³, and the runs with a collision over every T.
///
/// ```
/// use headway_sim::{law_search::follow_at_time_gaps, leaders::Event};
/// use headway_sim::models::{CarFollowingModel, idm::{Idm, IdmParams}};
/// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; 50], follower_speed_mps: vec![10.0; 50],
///     relative_speed_mps: vec![0.0; 50], leader_speed_mps: vec![10.0; 50] };
/// let idm = || -> anyhow::Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
/// let (jerk, collisions) = follow_at_time_gaps(&idm, &[e], &[1.0, 2.0]).unwrap();
/// assert_eq!((jerk.len(), collisions), (2, 0));
/// ```
pub fn follow_at_time_gaps<'m>(
    model: &dyn Fn() -> Result<Box<dyn CarFollowingModel + 'm>>,
    events: &[Event],
    time_gaps_s: &[f64],
) -> Result<(Vec<f64>, usize)> {
    let mut jerk = Vec::with_capacity(time_gaps_s.len());
    let mut collisions = 0;
    for &t in time_gaps_s {
        let runs = simulate_events(model()?.as_mut(), events, t)?;
        collisions += runs.iter().filter(|r| r.collision_step.is_some()).count();
        jerk.push(mean_abs_jerk_from(&runs, 1));
    }
    Ok((jerk, collisions))
}

/// The events with the config's leader noise on each leader, in order.
fn noisy_leaders(events: &[Event], cfg: &LawSearchConfig) -> Result<Vec<Event>> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.noise_seed);
    events
        .iter()
        .map(|e| {
            ensure!(
                (e.dt - STEP_S).abs() < 1e-9,
                "event {}: time step {} s, but the law's memories step at {STEP_S} s",
                e.id,
                e.dt
            );
            cfg.leader_noise
                .validate(e.dt)
                .with_context(|| format!("event {}", e.id))?;
            let leader_speed_mps = cfg
                .leader_noise
                .perturb(&e.leader_speed_mps, e.dt, &mut rng);
            let relative_speed_mps = leader_speed_mps
                .iter()
                .zip(&e.follower_speed_mps)
                .map(|(l, f)| l - f)
                .collect();
            Ok(Event {
                leader_speed_mps,
                relative_speed_mps,
                ..e.clone()
            })
        })
        .collect()
}

/// Whether a law meets every line of the characterisation: the caller's
/// (`headway law-search` characterises the law behind the radar, as
/// `headway characterize --policy cth` does).
pub type Verdict<'a> = dyn Fn(&CthParams) -> Result<bool> + 'a;

/// Search (module docs). `selection` are the events the picks are chosen on.
///
/// ```no_run
/// use headway_sim::characterize::{characterize, CharacterizeConfig};
/// use headway_sim::law_search::{law_search, LawSearchConfig};
/// use headway_sim::models::{cth::Cth, CarFollowingModel};
/// let events = headway_io::events::read_events("validation.csv.gz".as_ref()).unwrap();
/// let ccfg = CharacterizeConfig::default();
/// let verdict = |p: &headway_sim::models::cth::CthParams| -> anyhow::Result<bool> {
///     let p = *p;
///     let law = move || -> anyhow::Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Cth::new(p)?)) };
///     Ok(characterize(&law, &ccfg)?.checks.all().iter().all(|c| c.holds))
/// };
/// let s = law_search(&events, &LawSearchConfig::default(), &verdict).unwrap();
/// println!("{:?}", s.picks);
/// ```
pub fn law_search(
    selection: &[Event],
    cfg: &LawSearchConfig,
    meets_every_line: &Verdict<'_>,
) -> Result<LawSearch> {
    ensure!(!selection.is_empty(), "no selection events to search on");
    ensure!(
        !cfg.time_gaps_s.is_empty(),
        "the law search needs at least one time gap"
    );
    let selection = noisy_leaders(selection, cfg)?;
    let selection = &selection[..];
    let idm =
        || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
    let (idm_mean_abs_jerk, idm_collisions) =
        follow_at_time_gaps(&idm, selection, &cfg.time_gaps_s)?;
    ensure!(idm_collisions == 0, "IDM collides on a selection event");
    ensure!(
        idm_mean_abs_jerk.iter().all(|j| j.is_finite() && *j > 0.0),
        "IDM's mean |jerk| on the selection events must be positive to compare with, got {idm_mean_abs_jerk:?}"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let laws: Vec<CthParams> = std::iter::once(CthParams::default())
        .chain((0..cfg.samples).map(|_| draw_law(&mut rng)))
        .collect();
    let mut candidates = laws
        .into_par_iter()
        .map(|params| {
            let law = || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Cth::new(params)?)) };
            let (jerk, collisions) = follow_at_time_gaps(&law, selection, &cfg.time_gaps_s)?;
            let mean_abs_jerk = (collisions == 0).then_some(jerk);
            Ok(Candidate {
                params,
                mean_abs_jerk,
                meets_every_line: None,
            })
        })
        .collect::<Result<Vec<_>>>()?;

    let ratios: Vec<Option<Vec<f64>>> = candidates
        .iter()
        .map(|c| {
            let j = c.mean_abs_jerk.as_ref()?;
            Some(
                j.iter()
                    .zip(&idm_mean_abs_jerk)
                    .map(|(a, b)| a / b)
                    .collect(),
            )
        })
        .collect();
    let mut verdicts: Vec<Option<bool>> = vec![None; candidates.len()];
    let objectives = cfg
        .time_gaps_s
        .iter()
        .enumerate()
        .map(|(k, t)| (format!("T = {t} s"), Some(k)))
        .chain(std::iter::once(("every T".to_string(), None)));
    let mut picks = Vec::new();
    for (objective, at) in objectives {
        let score = |r: &[f64]| match at {
            Some(k) => r[k],
            None => r.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        };
        let mut order: Vec<(f64, usize)> = ratios
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.as_ref().map(|r| (score(r), i)))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut pick = Pick {
            objective,
            candidate: None,
            characterized: 0,
            selection_ratio: None,
        };
        for &(_, i) in order
            .iter()
            .take(cfg.max_characterized.unwrap_or(usize::MAX))
        {
            pick.characterized += 1;
            let meets = match verdicts[i] {
                Some(v) => v,
                None => *verdicts[i].insert(meets_every_line(&candidates[i].params)?),
            };
            if meets {
                pick.candidate = Some(i);
                pick.selection_ratio = ratios[i].clone();
                break;
            }
        }
        picks.push(pick);
    }
    for (c, verdict) in candidates.iter_mut().zip(verdicts) {
        c.meets_every_line = verdict;
    }
    Ok(LawSearch {
        config: cfg.clone(),
        idm_mean_abs_jerk,
        candidates,
        picks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterize::{characterize, CharacterizeConfig};

    /// A leader that brakes and speeds up again, with small fast wiggles.
    fn events() -> Vec<Event> {
        (0..4)
            .map(|k| {
                let n = 300;
                let v0 = 8.0 + 4.0 * k as f64;
                let leader: Vec<f64> = (0..n)
                    .map(|i| {
                        let t = i as f64 * 0.1;
                        v0 - 2.0 * (0.2 * t).sin().max(0.0) + 0.2 * (3.0 * t).sin()
                    })
                    .collect();
                Event {
                    id: k.to_string(),
                    dt: 0.1,
                    gap_m: vec![2.0 + 1.5 * v0; n],
                    follower_speed_mps: vec![v0; n],
                    relative_speed_mps: vec![0.0; n],
                    leader_speed_mps: leader,
                }
            })
            .collect()
    }

    fn verdict(p: &CthParams) -> Result<bool> {
        let p = *p;
        let law = move || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Cth::new(p)?)) };
        let c = characterize(&law, &CharacterizeConfig::quick())?;
        Ok(c.checks.all().iter().all(|check| check.holds))
    }

    fn config() -> LawSearchConfig {
        LawSearchConfig {
            samples: 12,
            seed: 3,
            time_gaps_s: vec![1.0, 2.0],
            ..LawSearchConfig::default()
        }
    }

    /// Every pick meets every line and is the lowest of its objective among
    /// the candidates that do: the search skips only failing candidates.
    #[test]
    fn each_pick_is_the_smoothest_candidate_that_meets_every_line() {
        let s = law_search(&events(), &config(), &verdict).unwrap();
        assert_eq!(s.candidates.len(), 13);
        assert_eq!(s.candidates[0].params, CthParams::default());
        assert_eq!(s.picks.len(), 3);
        let meets: Vec<bool> = s
            .candidates
            .iter()
            .map(|c| c.mean_abs_jerk.is_some() && verdict(&c.params).unwrap())
            .collect();
        assert!(meets[0], "the default law meets every line");
        assert!(
            meets.iter().any(|m| !m),
            "some draw fails a line, so the test can tell"
        );
        let ratios = |c: &Candidate| -> Vec<f64> {
            let j = c.mean_abs_jerk.as_ref().unwrap();
            j.iter()
                .zip(&s.idm_mean_abs_jerk)
                .map(|(a, b)| a / b)
                .collect()
        };
        let objective = |k: usize, r: &[f64]| if k < 2 { r[k] } else { r[0].max(r[1]) };
        for (k, pick) in s.picks.iter().enumerate() {
            let i = pick.candidate.expect("the default law at least");
            assert!(meets[i], "{}", pick.objective);
            let best = objective(k, &ratios(&s.candidates[i]));
            for (j, c) in s.candidates.iter().enumerate() {
                if meets[j] {
                    assert!(
                        best <= objective(k, &ratios(c)),
                        "{}: {j} beats {i}",
                        pick.objective
                    );
                }
            }
            assert_eq!(
                pick.selection_ratio.as_deref(),
                Some(&ratios(&s.candidates[i])[..])
            );
        }
        assert_eq!(s.picks[2].objective, "every T");
        for (c, m) in s.candidates.iter().zip(&meets) {
            if let Some(v) = c.meets_every_line {
                assert_eq!(v, *m, "{:?}", c.params);
            }
        }
        // The same seeds draw the same laws and the same noise.
        assert_eq!(law_search(&events(), &config(), &verdict).unwrap(), s);
    }

    /// With no law meeting every line within the budget, no pick.
    #[test]
    fn an_objective_without_a_passing_law_has_no_pick() {
        let cfg = LawSearchConfig {
            max_characterized: Some(2),
            ..config()
        };
        let s = law_search(&events(), &cfg, &|_: &CthParams| Ok(false)).unwrap();
        for pick in &s.picks {
            assert_eq!(
                (pick.candidate, pick.characterized),
                (None, 2),
                "{}",
                pick.objective
            );
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let e = law_search(&[], &config(), &verdict).unwrap_err();
        assert!(e.to_string().contains("selection events"), "{e}");
        let mut coarse = events();
        coarse[1].dt = 0.2;
        let e = format!(
            "{:#}",
            law_search(&coarse, &config(), &verdict).unwrap_err()
        );
        assert!(e.contains("event 1") && e.contains("0.1 s"), "{e}");
    }
}
