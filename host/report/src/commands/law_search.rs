//! `headway law-search [--samples N] [--seed S] --out DIR`: the smoothest
//! law of the reference law's wider, nonlinear family that meets every line
//! of `headway characterize` (`docs/science.md` §9.10,
//! [`headway_sim::law_search`]). The picks are chosen on the selection
//! (validation) events and then measured on the test events, each beside
//! IDM.
//!
//! Writes into `DIR`: `law_search.json` (the inputs, every candidate, the
//! picks with their test figures) and `summary.txt`. Everything is computed
//! before the folder is touched.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

use super::characterize::model_factory;
use super::models::IdmSet;
use super::policy_file::{reference_spec, PolicyFile};
use headway_io::events::read_events;
use headway_io::output::{OutDir, RunInfo};
use headway_sim::characterize::{characterize, CharacterizeConfig};
use headway_sim::law_search::{follow_at_time_gaps, law_search, LawSearch, LawSearchConfig};
use headway_sim::models::cth::{CthParams, STEP_S};

/// A pick followed over the test events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestedPick {
    /// The objective it was picked for.
    pub objective: String,
    /// The law.
    pub params: CthParams,
    /// The law as a `--policy` spec, its values in full ([`reference_spec`]).
    pub policy: String,
    /// Its mean |jerk| over IDM's at each T on the selection events.
    pub selection_ratio: Vec<f64>,
    /// Its mean |jerk| at each T on the test events, m/s³.
    pub test_mean_abs_jerk: Vec<f64>,
    /// The same over IDM's.
    pub test_ratio: Vec<f64>,
    /// Collisions on the test events, over every T.
    pub test_collisions: usize,
}

/// What `law_search.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LawSearchReport {
    /// Provenance.
    pub run: RunInfo,
    /// The events the picks are chosen on.
    pub selection_file: String,
    /// The events the picks are measured on.
    pub test_file: String,
    /// IDM's mean |jerk| at each T on the test events, m/s³.
    pub idm_test_mean_abs_jerk: Vec<f64>,
    /// IDM's collisions on the test events, over every T.
    pub idm_test_collisions: usize,
    /// The characterisation each candidate is checked under.
    pub characterize: CharacterizeConfig,
    /// The objectives that have a pick, measured on the test events.
    pub picks: Vec<TestedPick>,
    /// The search itself (every candidate on the selection events).
    pub search: LawSearch,
}

/// Search on `selection_file`, measure the picks on `test_file`, write `out`.
pub fn law_search_to(
    selection_file: &Path,
    test_file: &Path,
    cfg: &LawSearchConfig,
    out: &Path,
) -> Result<LawSearchReport> {
    ensure!(
        !cfg.time_gaps_s.is_empty(),
        "--time-gaps: give at least one time gap"
    );
    let selection = read_events(selection_file)?;
    let test = read_events(test_file)?;
    let characterize_cfg = CharacterizeConfig::default();
    characterize_cfg.validate()?;
    ensure!(
        (characterize_cfg.dt_s - STEP_S).abs() < 1e-9,
        "the characterisation steps at {} s, the law's memories at {STEP_S} s",
        characterize_cfg.dt_s
    );
    let meets_every_line = |p: &CthParams| -> Result<bool> {
        let law = PolicyFile::Reference(*p);
        let factory = model_factory(&law, Some(characterize_cfg.radar));
        let c = characterize(&factory, &characterize_cfg)?;
        Ok(c.checks.all().iter().all(|check| check.holds))
    };
    let search = law_search(&selection, cfg, &meets_every_line)
        .with_context(|| format!("the law search on {}", selection_file.display()))?;
    let ts = &cfg.time_gaps_s;
    let idm = PolicyFile::Idm(IdmSet::Spec);
    let (idm_test, idm_test_collisions) = follow_at_time_gaps(&|| idm.model(), &test, ts)
        .with_context(|| format!("IDM on {}", test_file.display()))?;
    ensure!(
        idm_test.iter().all(|j| j.is_finite() && *j > 0.0),
        "IDM's mean |jerk| on {} must be positive to compare with, got {idm_test:?}",
        test_file.display()
    );
    let mut picks = Vec::new();
    for pick in &search.picks {
        let (Some(i), Some(selection_ratio)) = (pick.candidate, pick.selection_ratio.clone())
        else {
            continue;
        };
        let params = search.candidates[i].params;
        let law = PolicyFile::Reference(params);
        let (jerk, collisions) = follow_at_time_gaps(&|| law.model(), &test, ts)
            .with_context(|| format!("the {} pick on {}", pick.objective, test_file.display()))?;
        picks.push(TestedPick {
            objective: pick.objective.clone(),
            params,
            policy: reference_spec(&params),
            selection_ratio,
            test_ratio: jerk.iter().zip(&idm_test).map(|(a, b)| a / b).collect(),
            test_mean_abs_jerk: jerk,
            test_collisions: collisions,
        });
    }
    let config = serde_json::json!({
        "selection_file": selection_file.display().to_string(),
        "test_file": test_file.display().to_string(),
        "law_search": cfg, "characterize": characterize_cfg,
    });
    let report = LawSearchReport {
        run: RunInfo::new("law-search", Some(cfg.seed), config),
        selection_file: selection_file.display().to_string(),
        test_file: test_file.display().to_string(),
        idm_test_mean_abs_jerk: idm_test,
        idm_test_collisions,
        characterize: characterize_cfg,
        picks,
        search,
    };
    let dir = OutDir::create(out)?;
    dir.write_bytes("summary.txt", summary_text(&report).as_bytes())?;
    dir.write_json("law_search.json", &report)?;
    Ok(report)
}

fn list(xs: &[f64]) -> String {
    xs.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The summary `law-search` prints and writes to `summary.txt`.
pub fn summary_text(r: &LawSearchReport) -> String {
    let s_cfg = &r.search.config;
    let ts: Vec<String> = s_cfg.time_gaps_s.iter().map(|t| t.to_string()).collect();
    let collision_free = r
        .search
        .candidates
        .iter()
        .filter(|c| c.mean_abs_jerk.is_some())
        .count();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} laws (the default and {} drawn with seed {}), {collision_free} without a collision on {} (leader noise σ_a {} m/s², seed {})",
        r.search.candidates.len(),
        s_cfg.samples,
        s_cfg.seed,
        r.selection_file,
        s_cfg.leader_noise.accel_std_mps2,
        s_cfg.noise_seed
    );
    let _ = writeln!(
        s,
        "IDM mean |jerk| at T = {} s: selection {}, test {} m/s³ ({} test collisions)",
        ts.join(" / "),
        list(&r.search.idm_mean_abs_jerk),
        list(&r.idm_test_mean_abs_jerk),
        r.idm_test_collisions
    );
    type HasOption = fn(&CthParams) -> bool;
    let options: [(&str, HasOption); 4] = [
        ("no option", |p| {
            p.closing_rel_speed_gain.is_none() && !p.has_memory()
        }),
        ("a closing gain", |p| p.closing_rel_speed_gain.is_some()),
        ("a prefilter", CthParams::has_prefilter),
        ("a command lag", |p| p.smoothing < 1.0),
    ];
    let counts: Vec<String> = options
        .iter()
        .map(|(name, has)| {
            let checked: Vec<bool> = r
                .search
                .candidates
                .iter()
                .filter(|c| has(&c.params))
                .filter_map(|c| c.meets_every_line)
                .collect();
            let met = checked.iter().filter(|m| **m).count();
            format!("{name} {met} of {}", checked.len())
        })
        .collect();
    let _ = writeln!(
        s,
        "characterised laws that meet every line, by option: {}",
        counts.join(", ")
    );
    let _ = writeln!(
        s,
        "per objective, the law smoothest on the selection events that meets every line of characterize (mean |jerk| over IDM's):"
    );
    for p in &r.search.picks {
        let Some(t) = r.picks.iter().find(|t| t.objective == p.objective) else {
            let _ = writeln!(
                s,
                "  {}: none of the {} characterised (the smoothest first) meets every line",
                p.objective, p.characterized
            );
            continue;
        };
        let _ = writeln!(
            s,
            "  {}: {} ({} characterised): selection {}, test {} (jerk {} m/s³, {} collisions)",
            t.objective,
            t.policy,
            p.characterized,
            list(&t.selection_ratio),
            list(&t.test_ratio),
            list(&t.test_mean_abs_jerk),
            t.test_collisions
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::policy_file::load;
    use headway_io::data_dir::{resolve, test_events, Split};

    /// A small search on the shipped data: the picks' specs load back to
    /// their laws, the test figures are IDM's ratios, the files are written.
    #[test]
    fn a_small_search_writes_its_picks() {
        let data = resolve(None).unwrap();
        let out = tempfile::tempdir().unwrap();
        let cfg = LawSearchConfig {
            samples: 4,
            ..LawSearchConfig::default()
        };
        let r = law_search_to(
            &Split::of(&data, 1).validation,
            &test_events(&data),
            &cfg,
            out.path(),
        )
        .unwrap();
        assert_eq!(r.search.candidates.len(), 5);
        assert!(!r.picks.is_empty(), "the default law meets every line");
        for t in &r.picks {
            let PolicyFile::Reference(p) = load(&t.policy, IdmSet::Spec).unwrap() else {
                panic!("{}", t.policy)
            };
            assert_eq!(p, t.params);
            for (k, ratio) in t.test_ratio.iter().enumerate() {
                let expected = t.test_mean_abs_jerk[k] / r.idm_test_mean_abs_jerk[k];
                assert!((ratio - expected).abs() < 1e-12);
            }
        }
        let summary = std::fs::read_to_string(out.path().join("summary.txt")).unwrap();
        assert_eq!(summary, summary_text(&r));
        assert!(summary.contains(&r.picks[0].policy), "{summary}");
        assert!(out.path().join("law_search.json").is_file());
    }
}
