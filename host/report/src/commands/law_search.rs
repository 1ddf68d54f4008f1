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

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use headway_io::events::read_events;
use headway_io::output::{OutDir, RunInfo};
use headway_sim::characterize::CharacterizeConfig;
use headway_sim::law_search::{follow_at_time_gaps, law_search, LawSearch, LawSearchConfig};
use headway_sim::models::cth::{Cth, CthParams};
use headway_sim::models::idm::{Idm, IdmParams};
use headway_sim::models::CarFollowingModel;

/// A pick followed over the test events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestedPick {
    /// The objective it was picked for.
    pub objective: String,
    /// The law.
    pub params: CthParams,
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
    let selection = read_events(selection_file)?;
    let test = read_events(test_file)?;
    let characterize_cfg = CharacterizeConfig::default();
    let search = law_search(&selection, cfg, &characterize_cfg)
        .with_context(|| format!("the law search on {}", selection_file.display()))?;
    let ts = &cfg.time_gaps_s;
    let idm =
        || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
    let (idm_test, _) = follow_at_time_gaps(&idm, &test, ts)
        .with_context(|| format!("IDM on {}", test_file.display()))?;
    let mut picks = Vec::new();
    for pick in &search.picks {
        let (Some(i), Some(selection_ratio)) = (pick.candidate, pick.selection_ratio.clone())
        else {
            continue;
        };
        let params = search.candidates[i].params;
        let law = move || -> Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Cth::new(params)?)) };
        let (jerk, collisions) = follow_at_time_gaps(&law, &test, ts)
            .with_context(|| format!("the {} pick on {}", pick.objective, test_file.display()))?;
        picks.push(TestedPick {
            objective: pick.objective.clone(),
            params,
            selection_ratio,
            test_ratio: jerk.iter().zip(&idm_test).map(|(a, b)| a / b).collect(),
            test_mean_abs_jerk: jerk,
            test_collisions: collisions,
        });
    }
    let config = serde_json::json!({
        "selection_file": selection_file.display().to_string(),
        "test_file": test_file.display().to_string(),
        "law_search": cfg, "characterize": "CharacterizeConfig::default()",
    });
    let report = LawSearchReport {
        run: RunInfo::new("law-search", Some(cfg.seed), config),
        selection_file: selection_file.display().to_string(),
        test_file: test_file.display().to_string(),
        idm_test_mean_abs_jerk: idm_test,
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
        "{} laws (the default and {} drawn with seed {}), {collision_free} without a collision on {} (leader noise σ_a {} m/s²)",
        r.search.candidates.len(),
        s_cfg.samples,
        s_cfg.seed,
        r.selection_file,
        s_cfg.leader_noise.accel_std_mps2
    );
    let _ = writeln!(
        s,
        "IDM mean |jerk| at T = {} s: selection {}, test {} m/s³",
        ts.join(" / "),
        list(&r.search.idm_mean_abs_jerk),
        list(&r.idm_test_mean_abs_jerk)
    );
    let _ = writeln!(
        s,
        "the smoothest law that meets every line of characterize, per objective (mean |jerk| over IDM's):"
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
        let q = &t.params;
        let closing = q
            .closing_rel_speed_gain
            .map_or("-".to_string(), |k| format!("{k:.2}"));
        let _ = writeln!(
            s,
            "  {}: k_S {:.3}, k_V {:.2}, closing k_V {closing}, α {:.2}, τ {:.2} s, δ {:.2} m/s ({} characterised): selection {}, test {} (jerk {} m/s³, {} collisions)",
            t.objective,
            q.gap_gain_per_s2,
            q.rel_speed_gain,
            q.smoothing,
            q.leader_filter_s,
            q.leader_deadband_mps,
            p.characterized,
            list(&t.selection_ratio),
            list(&t.test_ratio),
            list(&t.test_mean_abs_jerk),
            t.test_collisions
        );
    }
    s
}
