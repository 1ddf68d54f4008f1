//! What string stability costs in jerk (`docs/science.md` §9.8): the
//! lowest RMS jerk a string-stable follower that holds `S* = S0 + vT` can
//! have behind given leaders, in the small-signal (linear) picture.
//!
//! Let Γ(s) be the transfer function from the leader's speed to the
//! follower's. A follower whose equilibrium gap is `S0 + vT` trails a
//! slowly changing leader by T, so `Γ(s) = 1 − Ts + O(s²)`; it is string
//! stable in L2 when `|Γ(jω)| ≤ 1` at every ω. For such a Γ, stable, the
//! Poisson integral of `ln Γ` on the right half plane gives
//!
//! ```text
//! ∫₀^∞ ln(1/|Γ(jω)|) dω/ω²  ≤  πT/2                          (the budget)
//! ```
//!
//! with equality when Γ is minimum phase and has no delay: the reference
//! law with `k_V = 1` (`Γ = 1/(1 + Ts)`, §2c) spends all of it. The
//! follower's jerk spectrum is `|Γ|²` times the leader's, Φ(ω), so the
//! lowest RMS jerk within the budget is a water-filling,
//! `|Γ|² = min(1, μ / (Φ(ω) ω²))` with μ set so the budget is spent
//! ([`floor_gain2`]). The floor takes the whole budget for the frequencies
//! up to Nyquist, so it is a lower bound for any such follower.
//!
//! [`jerk_floor`] puts beside it the law's ratio and that of the best
//! follower with a two-state memory: a second-order Butterworth low-pass
//! on the leader in front of the law, whose time gap is shortened by the
//! filter's delay so that the pair still holds `S0 + vT`
//! ([`prefiltered_gain2`]).
//!
//! ```
//! use headway_sim::jerk_floor::{law_gain2, string_budget};
//! assert!((string_budget(1.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
//! assert_eq!(law_gain2(1.0, 1.0), 0.5);
//! ```

use std::f64::consts::{FRAC_PI_2, PI, SQRT_2};

use anyhow::{ensure, Result};
use headway_io::events::Event;
use rustfft::{num_complex::Complex, FftPlanner};
use serde::{Deserialize, Serialize};

/// The leaders' jerk spectrum on a uniform frequency grid: bin `k` covers
/// `[kΔ, (k+1)Δ)` rad/s, `Δ = ω_Nyquist / bins`.
///
/// ```
/// use headway_sim::jerk_floor::JerkSpectrum;
/// let s = JerkSpectrum::white(4, 0.1);
/// assert_eq!(s.centre_rad_s(0), s.bin_rad_s / 2.0);
/// assert!((s.bin_rad_s * 4.0 - std::f64::consts::PI / 0.1).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JerkSpectrum {
    /// Δ, rad/s.
    pub bin_rad_s: f64,
    /// Power per bin, (m/s³)² per bin, up to a common factor.
    pub power: Vec<f64>,
    /// Welch segments averaged.
    pub segments: usize,
}

impl JerkSpectrum {
    /// A flat spectrum of `bins` bins up to the Nyquist frequency of step `dt`.
    ///
    /// ```
    /// let s = headway_sim::jerk_floor::JerkSpectrum::white(8, 0.1);
    /// assert!(s.power.iter().all(|&p| p == 1.0));
    /// ```
    pub fn white(bins: usize, dt: f64) -> Self {
        Self {
            bin_rad_s: PI / dt / bins as f64,
            power: vec![1.0; bins],
            segments: 0,
        }
    }

    /// The centre of bin `k`, rad/s.
    ///
    /// ```
    /// let s = headway_sim::jerk_floor::JerkSpectrum::white(10, 0.1);
    /// assert!((s.centre_rad_s(1) - 1.5 * s.bin_rad_s).abs() < 1e-12);
    /// ```
    pub fn centre_rad_s(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.bin_rad_s
    }

    /// Each bin's centre, rad/s.
    fn centres(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.power.len()).map(|k| self.centre_rad_s(k))
    }
}

/// Welch's estimate of the leaders' jerk spectrum: the jerk
/// `(v_{t+1} − 2v_t + v_{t−1}) / ΔT²` of each event's leader, cut into
/// Hann windows of `window` samples overlapping by half, averaged, then
/// interpolated linearly onto `bins` bins up to Nyquist. Events shorter
/// than a window are left out.
///
/// ```
/// use headway_io::events::Event;
/// use headway_sim::jerk_floor::leader_jerk_spectrum;
/// let n = 300;
/// let v: Vec<f64> = (0..n).map(|i| 10.0 + (1.5 * i as f64 * 0.1).sin()).collect();
/// let e = Event { id: "1".into(), dt: 0.1, gap_m: vec![20.0; n], follower_speed_mps: v.clone(),
///     relative_speed_mps: vec![0.0; n], leader_speed_mps: v };
/// let s = leader_jerk_spectrum(&[e], 128, 256).unwrap();
/// let peak = (0..256).max_by(|&a, &b| s.power[a].total_cmp(&s.power[b])).unwrap();
/// assert!((s.centre_rad_s(peak) - 1.5).abs() < 0.5, "{}", s.centre_rad_s(peak));
/// ```
pub fn leader_jerk_spectrum(events: &[Event], window: usize, bins: usize) -> Result<JerkSpectrum> {
    ensure!(
        window >= 8 && window.is_multiple_of(2),
        "the window must be an even number of samples >= 8, got {window}"
    );
    ensure!(bins >= 2, "the spectrum needs at least 2 bins, got {bins}");
    let dt = events.first().map_or(0.1, |e| e.dt);
    ensure!(
        events.iter().all(|e| (e.dt - dt).abs() < 1e-9),
        "the events must share one time step"
    );
    let fft = FftPlanner::<f64>::new().plan_fft_forward(window);
    let hann: Vec<f64> = (0..window)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / window as f64).cos())
        .collect();
    let mut welch = vec![0.0; window / 2 + 1];
    let mut segments = 0;
    let mut buf = vec![Complex::new(0.0, 0.0); window];
    for e in events {
        let jerk = leader_jerk(&e.leader_speed_mps, dt);
        let mut start = 0;
        while start + window <= jerk.len() {
            let seg = &jerk[start..start + window];
            let mean = seg.iter().sum::<f64>() / window as f64;
            for ((b, &j), &h) in buf.iter_mut().zip(seg).zip(&hann) {
                *b = Complex::new((j - mean) * h, 0.0);
            }
            fft.process(&mut buf);
            for (w, b) in welch.iter_mut().zip(&buf) {
                *w += b.norm_sqr();
            }
            segments += 1;
            start += window / 2;
        }
    }
    ensure!(
        segments > 0,
        "no event is longer than the {window}-sample window ({} events)",
        events.len()
    );
    let welch_bin = 2.0 * PI / (window as f64 * dt);
    let mut spectrum = JerkSpectrum {
        bin_rad_s: PI / dt / bins as f64,
        power: vec![0.0; bins],
        segments,
    };
    for k in 0..bins {
        let x = spectrum.centre_rad_s(k) / welch_bin;
        let i = (x.floor() as usize).min(welch.len() - 2);
        let f = x - i as f64;
        spectrum.power[k] = (welch[i] * (1.0 - f) + welch[i + 1] * f) / segments as f64;
    }
    Ok(spectrum)
}

/// The leader's jerk from its speeds, `(v[m] − 2v[m−1] + v[m−2]) / ΔT²`
/// for m = 2, …: element `m − 2` is the jerk at sample m.
///
/// ```
/// let j = headway_sim::jerk_floor::leader_jerk(&[0.0, 0.01, 0.04, 0.09], 0.1);
/// assert_eq!(j.len(), 2);
/// assert!(j.iter().all(|x| (x - 2.0).abs() < 1e-9));
/// ```
pub fn leader_jerk(speeds_mps: &[f64], dt_s: f64) -> Vec<f64> {
    speeds_mps
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]) / (dt_s * dt_s))
        .collect()
}

/// The budget `πT/2` of `∫₀^∞ ln(1/|Γ(jω)|) dω/ω²` for a follower that
/// holds `S0 + vT` (module docs).
///
/// ```
/// assert_eq!(headway_sim::jerk_floor::string_budget(2.0), std::f64::consts::PI);
/// ```
pub fn string_budget(time_gap_s: f64) -> f64 {
    FRAC_PI_2 * time_gap_s
}

/// `|Γ(jω)|²` of the reference law with `k_V = 1`: `Γ = 1/(1 + Ts)`
/// (`docs/science.md` §2c; `k_S` cancels).
///
/// ```
/// assert_eq!(headway_sim::jerk_floor::law_gain2(2.0, 0.0), 1.0);
/// ```
pub fn law_gain2(time_gap_s: f64, omega_rad_s: f64) -> f64 {
    1.0 / (1.0 + (time_gap_s * omega_rad_s).powi(2))
}

/// `|Γ(jω)|²` of the law behind a second-order Butterworth low-pass at
/// `ω_c` on the leader: `Γ = F(s) / (1 + (T − √2/ω_c) s)`, where `√2/ω_c`
/// is the filter's delay at low frequency, so the pair holds `S0 + vT`.
/// `None` when the law inside is left less than [`PREFILTER_MIN_INNER_S`].
///
/// ```
/// use headway_sim::jerk_floor::prefiltered_gain2;
/// assert_eq!(prefiltered_gain2(1.0, 1.0, 0.0), None); // delay √2 s > T
/// assert!((prefiltered_gain2(1.5, 2.0, 0.0).unwrap() - 1.0).abs() < 1e-12);
/// ```
pub fn prefiltered_gain2(time_gap_s: f64, cutoff_rad_s: f64, omega_rad_s: f64) -> Option<f64> {
    let inner = prefilter_inner_time_gap_s(time_gap_s, cutoff_rad_s);
    (inner >= PREFILTER_MIN_INNER_S).then(|| {
        let butterworth = 1.0 / (1.0 + (omega_rad_s / cutoff_rad_s).powi(4));
        butterworth * law_gain2(inner, omega_rad_s)
    })
}

/// The time gap left to the law behind a Butterworth prefilter at `ω_c`:
/// `T − √2/ω_c`, s (the filter's delay at low frequency is √2/ω_c).
///
/// ```
/// let t = headway_sim::jerk_floor::prefilter_inner_time_gap_s(1.5, std::f64::consts::SQRT_2);
/// assert!((t - 0.5).abs() < 1e-12);
/// ```
pub fn prefilter_inner_time_gap_s(time_gap_s: f64, cutoff_rad_s: f64) -> f64 {
    time_gap_s - SQRT_2 / cutoff_rad_s
}

/// The shortest time gap left to the law behind the prefilter, s: its
/// relative-speed gain is `k_V / T'`, and below 0.3 s that is more than
/// 3.3 1/s, a gain no radar's relative speed supports (without the limit
/// the search ends at T' of a few hundredths of a second).
pub const PREFILTER_MIN_INNER_S: f64 = 0.3;

/// The RMS jerk of a follower with `|Γ|² = gain2[k]` per bin, as a share
/// of the leaders' RMS jerk.
///
/// ```
/// use headway_sim::jerk_floor::{rms_jerk_ratio, JerkSpectrum};
/// let s = JerkSpectrum::white(4, 0.1);
/// assert_eq!(rms_jerk_ratio(&s, &[0.25; 4]), 0.5);
/// ```
pub fn rms_jerk_ratio(spectrum: &JerkSpectrum, gain2: &[f64]) -> f64 {
    let total: f64 = spectrum.power.iter().sum();
    let passed: f64 = spectrum.power.iter().zip(gain2).map(|(p, g)| p * g).sum();
    (passed / total).sqrt()
}

/// What a per-bin `|Γ|²` spends of the budget: `Σ_k ½ ln(1/g_k) (1/ω_lo,k − 1/ω_hi,k)`,
/// the integral for a gain constant on each bin. Bin 0 reaches ω = 0,
/// where a constant attenuation would cost without bound; there the
/// attenuation is taken to grow as ω², as a smooth Γ's does, reaching the
/// bin's value at its centre: `½ ln(1/g_0) · 4/Δ`.
///
/// ```
/// use headway_sim::jerk_floor::{budget_spent, JerkSpectrum};
/// let s = JerkSpectrum::white(4, 0.1);
/// assert_eq!(budget_spent(&s, &[1.0; 4]), 0.0);
/// let d = s.bin_rad_s;
/// let spent = budget_spent(&s, &[1.0, 0.5, 1.0, 1.0]);
/// assert!((spent - 0.5 * 2f64.ln() * (1.0 / d - 0.5 / d)).abs() < 1e-12);
/// ```
pub fn budget_spent(spectrum: &JerkSpectrum, gain2: &[f64]) -> f64 {
    let d = spectrum.bin_rad_s;
    gain2
        .iter()
        .enumerate()
        .map(|(k, &g)| {
            let attenuation = -0.5 * g.ln();
            if attenuation <= 0.0 {
                0.0
            } else if k == 0 {
                attenuation * 4.0 / d
            } else {
                attenuation * (1.0 / (k as f64 * d) - 1.0 / ((k + 1) as f64 * d))
            }
        })
        .sum()
}

/// The water-filling optimum within `budget`: `g_k = min(1, μ/(Φ_k ω_k²))`
/// (bin 0: 1), with μ found by bisection so that the budget is spent
/// (module docs).
///
/// ```
/// use headway_sim::jerk_floor::{budget_spent, floor_gain2, JerkSpectrum};
/// let s = JerkSpectrum::white(64, 0.1);
/// let g = floor_gain2(&s, 1.0);
/// assert!((budget_spent(&s, &g) - 1.0).abs() < 1e-6);
/// assert!(g.windows(2).all(|w| w[1] <= w[0])); // white jerk: attenuate the top
/// ```
pub fn floor_gain2(spectrum: &JerkSpectrum, budget: f64) -> Vec<f64> {
    let gains = |mu: f64| -> Vec<f64> {
        spectrum
            .centres()
            .zip(&spectrum.power)
            .enumerate()
            .map(|(k, (w, &p))| {
                if k == 0 || p <= 0.0 {
                    1.0
                } else {
                    (mu / (p * w * w)).min(1.0)
                }
            })
            .collect()
    };
    // μ spans the bins' Φω²: at the largest no bin attenuates.
    let top = spectrum
        .centres()
        .zip(&spectrum.power)
        .map(|(w, p)| p * w * w)
        .fold(0.0, f64::max);
    let (mut lo, mut hi) = (top * 1e-30, top.max(f64::MIN_POSITIVE));
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if budget_spent(spectrum, &gains(mid)) > budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    gains(hi)
}

/// One time gap of `headway jerk-floor`.
///
/// The prefilter row is the best two-state memory in front of the law:
/// it may come out above 1 (no such prefilter helps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JerkFloorRow {
    /// T, s.
    pub time_gap_s: f64,
    /// The budget πT/2.
    pub budget: f64,
    /// The law's (`Γ = 1/(1 + Ts)`) RMS jerk over the leaders'.
    pub law_rms_ratio: f64,
    /// What the law spends of the budget below Nyquist (the rest lies above).
    pub law_budget_spent: f64,
    /// The floor's RMS jerk over the leaders' (the whole budget below Nyquist).
    pub floor_rms_ratio: f64,
    /// `floor_rms_ratio / law_rms_ratio`.
    pub floor_over_law: f64,
    /// Cut-off of the best Butterworth prefilter with `|Γ| ≤ 1` in every bin, rad/s
    /// (`None`: no cut-off of the search keeps its delay below T).
    pub prefilter_cutoff_rad_s: Option<f64>,
    /// The time gap left to the law behind it, s (at least [`PREFILTER_MIN_INNER_S`]).
    pub prefilter_inner_time_gap_s: Option<f64>,
    /// That follower's RMS jerk over the law's.
    pub prefilter_over_law: Option<f64>,
}

/// The budget, the law, the floor and the best two-state prefilter at each
/// time gap (module docs). The prefilter's cut-off is searched over 200
/// values from 0.5 to 40 rad/s, log-spaced.
///
/// ```
/// use headway_sim::jerk_floor::{jerk_floor, JerkSpectrum};
/// let rows = jerk_floor(&JerkSpectrum::white(512, 0.1), &[1.0, 2.0]);
/// assert!(rows.iter().all(|r| r.floor_rms_ratio <= r.law_rms_ratio));
/// assert!(rows[1].floor_rms_ratio < rows[0].floor_rms_ratio); // a longer T buys more
/// ```
pub fn jerk_floor(spectrum: &JerkSpectrum, time_gaps_s: &[f64]) -> Vec<JerkFloorRow> {
    time_gaps_s
        .iter()
        .map(|&t| {
            let law: Vec<f64> = spectrum.centres().map(|w| law_gain2(t, w)).collect();
            let law_rms_ratio = rms_jerk_ratio(spectrum, &law);
            let budget = string_budget(t);
            let floor_rms_ratio = rms_jerk_ratio(spectrum, &floor_gain2(spectrum, budget));
            let best = (0..200)
                .map(|i| 0.5 * (80.0f64).powf(i as f64 / 199.0))
                .filter_map(|wc| {
                    let g: Option<Vec<f64>> = spectrum
                        .centres()
                        .map(|w| prefiltered_gain2(t, wc, w))
                        .collect();
                    let g = g?;
                    g.iter()
                        .all(|&x| x <= 1.0)
                        .then(|| (wc, rms_jerk_ratio(spectrum, &g)))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            JerkFloorRow {
                time_gap_s: t,
                budget,
                law_rms_ratio,
                law_budget_spent: budget_spent(spectrum, &law),
                floor_rms_ratio,
                floor_over_law: floor_rms_ratio / law_rms_ratio,
                prefilter_cutoff_rad_s: best.map(|b| b.0),
                prefilter_inner_time_gap_s: best.map(|b| prefilter_inner_time_gap_s(t, b.0)),
                prefilter_over_law: best.map(|b| b.1 / law_rms_ratio),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_first_order_law_spends_the_whole_budget_as_the_grid_grows() {
        // ∫₀^∞ ½ ln(1 + T²ω²) / ω² dω = πT/2; the grid misses the part above Nyquist.
        for t in [1.0, 1.5, 2.0] {
            let fine = JerkSpectrum::white(200_000, 0.001);
            let g: Vec<f64> = fine.centres().map(|w| law_gain2(t, w)).collect();
            let spent = budget_spent(&fine, &g);
            let tail = 1.0 / (PI / 0.001) * (1.0 + (t * PI / 0.001).ln()); // ∫ ln(Tω)/ω² above
            assert!(
                ((spent + tail) / string_budget(t) - 1.0).abs() < 0.01,
                "T {t}: spent {spent} + tail {tail} against {}",
                string_budget(t)
            );
        }
    }

    #[test]
    fn no_gain_within_the_budget_beats_the_floor() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut s = JerkSpectrum::white(64, 0.1);
        for p in &mut s.power {
            *p = rng.random_range(0.1..3.0);
        }
        let budget = 1.0;
        let floor = rms_jerk_ratio(&s, &floor_gain2(&s, budget));
        for _ in 0..500 {
            let mut g: Vec<f64> = (0..64).map(|_| rng.random_range(0.01..=1.0)).collect();
            g[0] = 1.0;
            // Scale the attenuation down until the budget holds.
            let spent = budget_spent(&s, &g);
            if spent > budget {
                let k = budget / spent;
                g.iter_mut().for_each(|x| *x = x.powf(k));
            }
            assert!(budget_spent(&s, &g) <= budget * (1.0 + 1e-9));
            assert!(rms_jerk_ratio(&s, &g) >= floor - 1e-9);
        }
    }

    #[test]
    fn a_larger_budget_lowers_the_floor_and_none_leaves_it_at_one() {
        let s = JerkSpectrum::white(128, 0.1);
        let at = |b| rms_jerk_ratio(&s, &floor_gain2(&s, b));
        assert!((at(0.0) - 1.0).abs() < 1e-6);
        assert!(at(2.0) < at(1.0) && at(1.0) < at(0.5));
    }

    #[test]
    fn the_prefilter_never_exceeds_unity_where_it_is_reported() {
        let rows = jerk_floor(&JerkSpectrum::white(256, 0.1), &[1.0, 1.5]);
        for r in &rows {
            let wc = r.prefilter_cutoff_rad_s.unwrap();
            let s = JerkSpectrum::white(256, 0.1);
            assert!(s
                .centres()
                .all(|w| prefiltered_gain2(r.time_gap_s, wc, w).unwrap() <= 1.0));
        }
    }
}
