//! `headway fd`: the fundamental diagram of a platoon behind the seeded OU
//! leader by Edie's method on parallelograms (see
//! [`headway_report::commands::fd`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::ValueEnum;

use crate::flags::{parse_duration, parse_followers, ModelArgs};
use headway_report::commands::fd::{fd_to, FdOptions};
use headway_sim::fd::{FdConfig, WindowMode};

/// The `--window` flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WindowArg {
    /// Between the leader's and the last follower's paths (`docs/science.md` §6 default).
    Platoon,
    /// The bounding box of all data (He & Wu's code).
    Bbox,
}

impl From<WindowArg> for WindowMode {
    fn from(w: WindowArg) -> Self {
        match w {
            WindowArg::Platoon => WindowMode::Platoon,
            WindowArg::Bbox => WindowMode::BoundingBox,
        }
    }
}

/// Flags of `headway fd`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Model and time gap of every follower.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Seed of the OU leader, the initial gaps and the candidate shuffle (recorded in fd.json).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of followers behind the leader (`docs/science.md` §5: 100).
    #[arg(long, default_value_t = 100, value_parser = parse_followers)]
    pub followers: usize,
    /// Length of the OU leader's run, s (§4: 900; at least 720, so that its
    /// 19 levels and 2 stops fit).
    #[arg(long, value_name = "S", default_value_t = 900.0, value_parser = parse_duration, allow_negative_numbers = true)]
    pub duration: f64,
    /// Data window: `platoon` (between leader and last follower, §6 default) or `bbox` (bounding box) [default: platoon, or the --fd-config file's window].
    #[arg(long, value_enum)]
    pub window: Option<WindowArg>,
    /// FD config as JSON (any subset of the fields of `headway_sim::fd::FdConfig`); `--window`, when given, overrides its window.
    #[arg(long = "fd-config", value_name = "FILE")]
    pub fd_config: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

impl Args {
    /// The library's options for these flags (reads `--fd-config`).
    pub fn options(&self) -> Result<FdOptions> {
        Ok(FdOptions {
            model: self.model.choice(),
            seed: self.seed,
            followers: self.followers,
            duration_s: self.duration,
            fd: fd_config(self)?,
            out: self.out.clone(),
        })
    }
}

/// The FD config named by the flags.
pub fn fd_config(args: &Args) -> Result<FdConfig> {
    let mut cfg = match &args.fd_config {
        None => FdConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read --fd-config {}", p.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("--fd-config {}: not a valid FD config", p.display()))?
        }
    };
    if let Some(w) = args.window {
        cfg.window = w.into();
    }
    cfg.validate().with_context(|| "--fd-config")?;
    Ok(cfg)
}

/// Run `headway fd`.
pub fn run(args: &Args) -> Result<()> {
    let report = fd_to(&args.options()?)?;
    println!(
        "capacity {:.0} veh/h at {:.1} veh/km ({} FD points, {} parallelograms) -> {}",
        report.capacity_veh_h,
        report.optimal_density_veh_km,
        report.points.len(),
        report.parallelograms.len(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(extra: &[&str]) -> std::result::Result<Args, clap::Error> {
        crate::flags::parse_flags(extra)
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_leader() {
        let dir = tempfile::tempdir().unwrap();
        let run = |seed: &str, name: &str| {
            let out = dir.path().join(name);
            let a = parse(&[
                "--seed",
                seed,
                "--followers",
                "40",
                "--duration",
                "900",
                "--out",
                out.to_str().unwrap(),
            ])
            .unwrap();
            fd_to(&a.options().unwrap()).unwrap();
            out
        };
        let a = run("1", "a");
        let b = run("1", "b");
        let c = run("2", "c");
        let ja = std::fs::read(a.join("fd.json")).unwrap();
        assert_eq!(ja, std::fs::read(b.join("fd.json")).unwrap());
        assert_eq!(
            std::fs::read(a.join("parallelograms.csv")).unwrap(),
            std::fs::read(b.join("parallelograms.csv")).unwrap()
        );
        let jc = std::fs::read(c.join("fd.json")).unwrap();
        assert_ne!(ja, jc);
        let va: serde_json::Value = serde_json::from_slice(&ja).unwrap();
        let vc: serde_json::Value = serde_json::from_slice(&jc).unwrap();
        assert_eq!(va["run"]["seed"], 1);
        assert_ne!(
            va["run"]["config"]["leader"]["segments"],
            vc["run"]["config"]["leader"]["segments"]
        );
        assert_eq!(va["run"]["config"]["fd"]["wave_speed_kmh"], -18.0);
        assert!(va["capacity_veh_h"].as_f64().unwrap() > 0.0);
        let p0 = &va["points"][0];
        for k in [
            "speed_kmh",
            "density_veh_km",
            "flow_veh_h",
            "parallelograms",
        ] {
            assert!(p0.get(k).is_some(), "points[0] lacks {k}");
        }
        for f in [
            "fd.csv",
            "parallelograms.csv",
            "time_space.png",
            "time_space.svg",
            "time_space_zoom.png",
            "flow_density.png",
            "flow_density.svg",
        ] {
            assert!(a.join(f).exists(), "{f} missing");
        }
        let csv = std::fs::read_to_string(a.join("fd.csv")).unwrap();
        assert!(csv.starts_with("speed_kmh,density_veh_km,flow_veh_h,parallelograms\n"));
        assert_eq!(
            csv.lines().count(),
            1 + va["points"].as_array().unwrap().len()
        );
    }

    #[test]
    fn bad_flags_and_config_are_named() {
        let e = crate::flags::flag_error::<Args>(&["--window", "box", "--out", "x"]);
        assert!(e.contains("--window"), "{e}");
        let e = crate::flags::flag_error::<Args>(&["--duration", "-5", "--out", "x"]);
        assert!(e.contains("--duration"), "{e}");
        let e = crate::flags::flag_error::<Args>(&["--followers", "many", "--out", "x"]);
        assert!(e.contains("--followers"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("fd.json");
        std::fs::write(&cfg, r#"{"height": -2}"#).unwrap();
        let out = dir.path().join("never");
        let a = parse(&[
            "--fd-config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        let e = format!("{:#}", a.options().and_then(|o| fd_to(&o)).unwrap_err());
        assert!(e.contains("--fd-config") && e.contains("height"), "{e}");
        assert!(!out.exists(), "no output folder for a failed run");
        // The window: flag over file over default.
        assert_eq!(
            fd_config(&parse(&["--out", "x"]).unwrap()).unwrap().window,
            WindowMode::Platoon
        );
        assert_eq!(
            fd_config(&parse(&["--window", "bbox", "--out", "x"]).unwrap())
                .unwrap()
                .window,
            WindowMode::BoundingBox
        );
        std::fs::write(&cfg, r#"{"window": "bounding_box"}"#).unwrap();
        let c = cfg.to_str().unwrap();
        assert_eq!(
            fd_config(&parse(&["--fd-config", c, "--out", "x"]).unwrap())
                .unwrap()
                .window,
            WindowMode::BoundingBox
        );
        assert_eq!(
            fd_config(&parse(&["--fd-config", c, "--window", "platoon", "--out", "x"]).unwrap())
                .unwrap()
                .window,
            WindowMode::Platoon
        );
        std::fs::write(&cfg, r#"{"hieght": 5}"#).unwrap();
        let e = format!("{:#}", a.options().and_then(|o| fd_to(&o)).unwrap_err());
        assert!(e.contains("hieght"), "{e}");
    }
}
