//! The characterisation behind the selection rule
//! ([`SelectionConfig::characterize`], `docs/science.md` §9.7): a small
//! grid of synthetic leaders ([`selection_grid`]) run through
//! [`headway_sim::characterize`] behind the firmware's radar, summarised
//! as a [`SelectionCheck`]. It never reads an event file, so the test
//! events stay out of the choice of `actor_best`.

use std::sync::Arc;

use anyhow::Result;
use headway_sim::characterize::approach::ApproachCase;
use headway_sim::characterize::{characterize, CharacterizeConfig};
use headway_sim::models::CarFollowingModel;
use headway_sim::sensor::{NoTarget, Radar};
use serde::{Deserialize, Serialize};

use crate::model::PolicyModel;
use crate::td3::{Policy, SelectionConfig};

/// The characterisation grid of the selection, smaller than `headway
/// characterize`'s (a validation should stay cheap) and off the points the
/// report is judged on: steady state at 7.5, 12.5, 17.5 and 22.5 m/s (not
/// the `--quick` speeds 5, 10, ..., 25 m/s; the full grid's 2.5 m/s steps
/// do include them) from 0.8 and 1.2·S* (the report starts from 0.7 and
/// 1.3·S*), three approaches none of which the report runs, the fast
/// leader at 28 then 18 m/s (the report: 30 then 20), and platoons of 10
/// at 15 m/s with one frequency, 0.2 rad/s (the report: 20 at 10 and 20
/// m/s). With `full_platoons`: 20 followers at 12.5 and 17.5 m/s, and the
/// frequencies 0.1, 0.2 and 0.5 rad/s (the report: 0.05, 0.1, 0.2, 0.5 and 1).
///
/// ```
/// let g = headway_rl::trainer::selection_grid(false);
/// g.validate().unwrap();
/// let quick = headway_sim::characterize::CharacterizeConfig::quick();
/// let full = headway_sim::characterize::CharacterizeConfig::default();
/// assert!(g.steady.speeds_mps.iter().all(|v| !quick.steady.speeds_mps.contains(v)));
/// assert!(g.steady.start_factors.iter().all(|f| !full.steady.start_factors.contains(f)));
/// assert!(g.approach.cases.iter().all(|c| !full.approach.cases.contains(c)));
/// assert!(g.string.speeds_mps.iter().all(|v| !full.string.speeds_mps.contains(v)));
/// let long = headway_rl::trainer::selection_grid(true);
/// long.validate().unwrap();
/// assert_eq!((long.string.followers, full.string.followers), (20, 20));
/// assert!(long.string.speeds_mps.iter().all(|v| !full.string.speeds_mps.contains(v)));
/// ```
pub fn selection_grid(full_platoons: bool) -> CharacterizeConfig {
    let mut c = CharacterizeConfig::quick();
    c.steady.speeds_mps = vec![7.5, 12.5, 17.5, 22.5];
    c.steady.start_factors = vec![0.8, 1.2];
    let case = |leader_mps, follower_mps, gap0_m| ApproachCase {
        leader_mps,
        follower_mps,
        gap0_m,
    };
    c.approach.cases = vec![
        case(15.0, 15.0, 120.0),
        case(22.0, 22.0, 200.0),
        case(24.0, 18.0, 80.0),
    ];
    c.overspeed.fast_mps = 28.0;
    c.overspeed.slow_mps = 18.0;
    if full_platoons {
        c.string.followers = 20;
        c.string.speeds_mps = vec![12.5, 17.5];
        c.string.frequencies_rad_s = vec![0.1, 0.2, 0.5];
    } else {
        c.string.followers = 10;
        c.string.speeds_mps = vec![15.0];
        c.string.frequencies_rad_s = vec![0.2];
    }
    c
}

/// What the selection's characterisation found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionCheck {
    /// Failing rows over every check of `docs/science.md` §9.7
    /// ([`headway_sim::characterize::Checks::all`]).
    pub failures: usize,
    /// Largest |settled gap − S*| / S* over the steady rows.
    pub steady_max_rel_error: f64,
    /// Approaches that reached S* within 10 %, of all.
    pub approaches_reached: (usize, usize),
    /// Platoons string stable (L2), of all.
    pub platoons_stable: (usize, usize),
}

/// Characterise `policy` on [`selection_grid`] behind the firmware's radar
/// (the float policy sees the firmware's virtual leader beyond its range).
pub fn selection_check(policy: &Policy, selection: &SelectionConfig) -> Result<SelectionCheck> {
    let grid = selection_grid(selection.full_platoons);
    let shared = Arc::new(policy.clone());
    let radar = grid.radar;
    let factory = move || -> Result<Box<dyn CarFollowingModel>> {
        Ok(Box::new(Radar::new(
            Box::new(PolicyModel::new(shared.clone())),
            radar,
            NoTarget::Substitute,
        )))
    };
    let c = characterize(&factory, &grid)?;
    Ok(SelectionCheck {
        failures: c.checks.all().iter().map(|k| k.failures.len()).sum(),
        steady_max_rel_error: c
            .steady
            .iter()
            .map(|s| (s.error_m / s.s_star_m).abs())
            .fold(0.0, f64::max),
        approaches_reached: (
            c.approach.iter().filter(|a| a.reach_s.is_some()).count(),
            c.approach.len(),
        ),
        platoons_stable: (c.string.iter().filter(|s| s.stable).count(), c.string.len()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::td3::Td3Config;
    use rand::SeedableRng;

    #[test]
    fn an_untrained_actor_fails_rows_and_the_check_is_repeatable() {
        let p = Policy::new(
            &Td3Config::default(),
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(3),
        )
        .unwrap();
        let rule = SelectionConfig::default();
        let a = selection_check(&p, &rule).unwrap();
        assert!(a.failures > 0, "{a:?}");
        assert_eq!(a.approaches_reached.1, 9);
        assert_eq!(a, selection_check(&p, &rule).unwrap());
        let full = SelectionConfig {
            full_platoons: true,
            ..rule
        };
        assert_eq!(selection_check(&p, &full).unwrap().platoons_stable.1, 6);
    }
}
