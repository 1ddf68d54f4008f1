//! `headway jerk-floor [--events FILE] --out DIR`: what string stability
//! costs in jerk behind the test leaders (`docs/science.md` §9.8,
//! [`headway_sim::jerk_floor`]), beside the mean |jerk| that IDM and the
//! reference law reach when they follow the same events; and the bound in
//! the measured metric itself, the lowest mean |jerk| of a linear follower
//! without overshoot ([`headway_sim::jerk_bound`], §9.9), beside the mean
//! |jerk| of IDM and the law over the same samples.
//!
//! Writes into `DIR`:
//! - `jerk_floor.json`: the rows, the measured jerk, the inputs;
//! - `gain.png`/`.svg`: |Γ| against ω at the shortest T for the law, the
//!   floor and the best prefilter, with the leaders' jerk spectrum (peak 1);
//! - `summary.txt`.
//!
//! Everything is computed before the folder is touched.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

use super::models::IdmSet;
use super::policy_file::PolicyFile;
use crate::plot::{xy_chart, ChartSpec, Series};
use headway_io::events::read_events;
use headway_io::output::{OutDir, RunInfo};
use headway_sim::eval::mean_abs_jerk_from;
use headway_sim::jerk_bound::{jerk_bound, JerkBound, JerkBoundConfig};
use headway_sim::jerk_floor::{
    floor_gain2, jerk_floor, law_gain2, leader_jerk_spectrum, prefiltered_gain2, string_budget,
    JerkFloorRow, JerkSpectrum,
};
use headway_sim::models::cth::CthParams;
use headway_sim::platoon::simulate_events;

/// Welch window, samples (12.8 s at 10 Hz: most test events hold two).
pub const WINDOW: usize = 128;
/// Bins of the spectrum up to Nyquist.
pub const BINS: usize = 2048;

/// Mean |jerk| of IDM and of the reference law following the events at one T.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredJerk {
    /// T, s.
    pub time_gap_s: f64,
    /// The reference law with its defaults (`docs/science.md` §2c), m/s³.
    pub law_mean_abs_jerk: f64,
    /// IDM, the spec's set, m/s³.
    pub idm_mean_abs_jerk: f64,
    /// `idm / law`: the share of the law's jerk a controller must stay under to beat IDM.
    pub idm_over_law: f64,
    /// The law over the samples the bound covers (from sample K + 2 of each event), m/s³.
    pub law_steady_mean_abs_jerk: f64,
    /// IDM over the same samples, m/s³.
    pub idm_steady_mean_abs_jerk: f64,
}

/// What `jerk_floor.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JerkFloorReport {
    /// Provenance.
    pub run: RunInfo,
    /// The events file.
    pub events_file: String,
    /// Events read.
    pub events: usize,
    /// Welch segments of [`WINDOW`] samples in the spectrum.
    pub segments: usize,
    /// One row per T ([`headway_sim::jerk_floor::jerk_floor`]).
    pub rows: Vec<JerkFloorRow>,
    /// The same T followed in closed loop.
    pub measured: Vec<MeasuredJerk>,
    /// The bound in mean |jerk| at each T ([`headway_sim::jerk_bound`]).
    pub bounds: Vec<JerkBound>,
}

/// Compute the floor at each of `time_gaps_s` from the leaders of
/// `events_file`, follow the events with IDM and the law, and write `out`.
pub fn jerk_floor_to(
    events_file: &Path,
    time_gaps_s: &[f64],
    out: &Path,
) -> Result<JerkFloorReport> {
    ensure!(
        !time_gaps_s.is_empty(),
        "--time-gaps: give at least one time gap"
    );
    let events = read_events(events_file)?;
    let spectrum = leader_jerk_spectrum(&events, WINDOW, BINS)
        .with_context(|| format!("the leaders' jerk spectrum of {}", events_file.display()))?;
    let rows = jerk_floor(&spectrum, time_gaps_s);
    let bound_cfg = JerkBoundConfig::default();
    let mut measured = Vec::with_capacity(time_gaps_s.len());
    let mut bounds = Vec::with_capacity(time_gaps_s.len());
    for &t in time_gaps_s {
        let bound = jerk_bound(&events, t, &bound_cfg).with_context(|| {
            format!(
                "the mean |jerk| bound of {} at T = {t} s",
                events_file.display()
            )
        })?;
        // (mean |jerk| over whole events, over the samples the bound covers)
        let jerk = |p: PolicyFile| -> Result<(f64, f64)> {
            let mut model = p.model()?;
            let runs = simulate_events(model.as_mut(), &events, t)
                .with_context(|| format!("following {} at T = {t} s", events_file.display()))?;
            Ok((
                mean_abs_jerk_from(&runs, 1),
                mean_abs_jerk_from(&runs, bound.taps + 2),
            ))
        };
        let law = jerk(PolicyFile::Reference(CthParams::default()))?;
        let idm = jerk(PolicyFile::Idm(IdmSet::Spec))?;
        measured.push(MeasuredJerk {
            time_gap_s: t,
            law_mean_abs_jerk: law.0,
            idm_mean_abs_jerk: idm.0,
            idm_over_law: idm.0 / law.0,
            law_steady_mean_abs_jerk: law.1,
            idm_steady_mean_abs_jerk: idm.1,
        });
        bounds.push(bound);
    }
    let config = serde_json::json!({
        "events_file": events_file.display().to_string(), "time_gaps_s": time_gaps_s,
        "window": WINDOW, "bins": BINS, "jerk_bound": bound_cfg,
    });
    let report = JerkFloorReport {
        run: RunInfo::new("jerk-floor", None, config),
        events_file: events_file.display().to_string(),
        events: events.len(),
        segments: spectrum.segments,
        rows,
        measured,
        bounds,
    };
    let shortest = report
        .rows
        .iter()
        .min_by(|a, b| a.time_gap_s.total_cmp(&b.time_gap_s))
        .expect("at least one time gap (checked above)");
    let dir = OutDir::create(out)?;
    gain_figure(&dir, &spectrum, shortest)?;
    dir.write_bytes("summary.txt", summary_text(&report).as_bytes())?;
    dir.write_json("jerk_floor.json", &report)?;
    Ok(report)
}

/// |Γ| against ω at `row`'s T (the shortest), up to 10 rad/s.
fn gain_figure(dir: &OutDir, spectrum: &JerkSpectrum, row: &JerkFloorRow) -> Result<()> {
    let t = row.time_gap_s;
    let floor = floor_gain2(spectrum, string_budget(t));
    let top = spectrum.power.iter().copied().fold(0.0, f64::max);
    let shown: Vec<usize> = (0..spectrum.power.len())
        .filter(|&k| spectrum.centre_rad_s(k) <= 10.0)
        .collect();
    let curve = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        shown
            .iter()
            .map(|&k| (spectrum.centre_rad_s(k), f(k)))
            .collect()
    };
    let mut series = vec![
        Series::line(
            "law, k_V = 1: 1/(1+Ts)",
            curve(&|k| law_gain2(t, spectrum.centre_rad_s(k)).sqrt()),
        ),
        Series::line("floor (whole budget)", curve(&|k| floor[k].sqrt())),
    ];
    if let Some(wc) = row.prefilter_cutoff_rad_s {
        series.push(Series::line(
            &format!("Butterworth prefilter at {wc:.2} rad/s"),
            curve(&|k| {
                prefiltered_gain2(t, wc, spectrum.centre_rad_s(k))
                    .unwrap_or(f64::NAN)
                    .sqrt()
            }),
        ));
    }
    series.push(Series::line(
        "leaders' jerk spectrum (peak = 1)",
        curve(&|k| spectrum.power[k] / top),
    ));
    xy_chart(
        dir,
        "gain",
        &ChartSpec {
            y_range: Some((0.0, 1.05)),
            ..ChartSpec::new(
                &format!("Leader-to-follower speed gain |Γ(jω)| at T = {t} s"),
                "ω (rad/s)",
                "|Γ(jω)|",
            )
        },
        &series,
    )?;
    Ok(())
}

/// What `headway jerk-floor` prints.
pub fn summary_text(r: &JerkFloorReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} events, {} Welch segments of {WINDOW} samples ({})",
        r.events, r.segments, r.events_file
    );
    let _ = writeln!(
        s,
        "RMS jerk as a share of the leaders' (small-signal, docs/science.md §9.8):"
    );
    for row in &r.rows {
        let pre = match (
            row.prefilter_cutoff_rad_s,
            row.prefilter_inner_time_gap_s,
            row.prefilter_over_law,
        ) {
            (Some(wc), Some(ti), Some(x)) => {
                format!("{x:.3} of the law (cut-off {wc:.2} rad/s, law inside at T' = {ti:.2} s)")
            }
            _ => "none".into(),
        };
        let _ = writeln!(
            s,
            "  T = {} s: law {:.3} (spends {:.3} of the budget {:.3} below Nyquist), floor {:.3} = {:.3} of the law, best two-state prefilter {pre}",
            row.time_gap_s, row.law_rms_ratio, row.law_budget_spent, row.budget, row.floor_rms_ratio, row.floor_over_law
        );
    }
    let _ = writeln!(s, "mean |jerk| following the events:");
    for m in &r.measured {
        let _ = writeln!(
            s,
            "  T = {} s: law {:.3} m/s³, IDM {:.3} m/s³, IDM / law {:.3}",
            m.time_gap_s, m.law_mean_abs_jerk, m.idm_mean_abs_jerk, m.idm_over_law
        );
    }
    let _ = writeln!(
        s,
        "mean |jerk| from sample K + 2 of each event: the lowest of a linear follower without overshoot (docs/science.md §9.9), beside IDM and the law:"
    );
    for (b, m) in r.bounds.iter().zip(&r.measured) {
        let _ = writeln!(
            s,
            "  T = {} s: bound {:.3} m/s³ ({:.3} of the first-order follower's {:.3}; {} taps, {} samples, max gain {:.4}; with overshoot allowed {:.3}), IDM {:.3}, law {:.3}",
            b.time_gap_s, b.bound_mean_abs_jerk, b.bound_over_first_order, b.first_order_mean_abs_jerk,
            b.taps, b.samples, b.max_gain, b.l2_only_mean_abs_jerk, m.idm_steady_mean_abs_jerk,
            m.law_steady_mean_abs_jerk
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_has_a_row_per_time_gap_and_a_missing_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let events = dir.path().join("events.csv");
        let mut csv = String::from(
            "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n",
        );
        for e in 0..2 {
            for i in 0..400 {
                let vl = 10.0 + (0.1 * i as f64 * (1.0 + e as f64)).sin();
                let _ = writeln!(
                    csv,
                    "{e},{i},{:.1},20.0,10.0,{:.6},{vl:.6}",
                    i as f64 * 0.1,
                    vl - 10.0
                );
            }
        }
        std::fs::write(&events, csv).unwrap();
        let out = dir.path().join("out");
        let r = jerk_floor_to(&events, &[1.0, 2.0], &out).unwrap();
        assert_eq!(
            (r.rows.len(), r.measured.len(), r.bounds.len(), r.events),
            (2, 2, 2, 2)
        );
        assert!(r
            .bounds
            .iter()
            .all(|b| b.bound_mean_abs_jerk <= b.first_order_mean_abs_jerk + 1e-6));
        assert!(r.rows.iter().all(|x| x.floor_rms_ratio <= x.law_rms_ratio));
        assert!(out.join("jerk_floor.json").exists() && out.join("gain.svg").exists());
        let e = jerk_floor_to(&dir.path().join("none.csv"), &[1.0], &out).unwrap_err();
        assert!(format!("{e:#}").contains("none.csv"), "{e:#}");
    }
}
