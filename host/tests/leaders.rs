//! Leaders on the real NGSIM data (when present) and `headway data build`
//! end to end, on the real data and on a small synthetic data folder.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use clap::Parser;
use host::cli::{Cli, Command};
use host::leaders::cf_pairs::{read_folder, TeryzhConfig};
use host::leaders::dataset::merge_pairs;
use host::leaders::events::{read_events, write_events};
use host::leaders::Event;

/// The real data folder, or `None` (with the reason printed) when it is
/// absent; under `CI=true` a missing folder fails the test.
fn real_data() -> Option<PathBuf> {
    match host::data_dir::resolve(None) {
        Ok(p) => Some(p),
        Err(e) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true but the NGSIM data is missing: {e:#}");
            }
            eprintln!("skipped: {e:#}");
            None
        }
    }
}

fn run_cli(args: &[&str]) -> anyhow::Result<()> {
    let cli = Cli::try_parse_from(args).map_err(|e| anyhow::anyhow!("{e}"))?;
    match &cli.command {
        Command::Data(a) => host::cli::data::run(a),
        _ => unreachable!("only data commands here"),
    }
}

#[test]
fn real_test_events() {
    let Some(data) = real_data() else { return };
    let t0 = std::time::Instant::now();
    let ev = read_events(&host::data_dir::test_events(&data)).unwrap();
    eprintln!("read 403 test events in {:?}", t0.elapsed());
    assert_eq!(ev.len(), 403);
    assert_eq!(ev.iter().map(Event::len).sum::<usize>(), 98_276);
    let lens: Vec<usize> = ev.iter().map(Event::len).collect();
    assert_eq!(
        (*lens.iter().min().unwrap(), *lens.iter().max().unwrap()),
        (151, 503)
    );
    assert_eq!(ev[0].id, "0");
    assert_eq!(ev[402].id, "402");
    assert!(ev.iter().all(|e| e.dt == 0.1));
    // First row of the file, by hand.
    assert_eq!(ev[0].gap_m[0], 19.550180);
    assert_eq!(ev[0].follower_speed_mps[0], 8.594811);
    // README facts: follower speeds 5.0 to 25.5 m/s, gaps 0.07 to 61.1 m, and
    // the semi-implicit update gap[t+1] = gap[t] + 0.1 rel[t+1] (README: within
    // 2.2e-4 m; measured here 2.6e-4 m, six-decimal rounding of three numbers).
    let all = |f: fn(&Event) -> &Vec<f64>| ev.iter().flat_map(move |e| f(e).iter().copied());
    let vmin = all(|e| &e.follower_speed_mps).fold(f64::INFINITY, f64::min);
    let vmax = all(|e| &e.follower_speed_mps).fold(0.0, f64::max);
    assert!(
        (4.99..5.01).contains(&vmin) && (25.5..25.6).contains(&vmax),
        "{vmin} {vmax}"
    );
    let gmin = all(|e| &e.gap_m).fold(f64::INFINITY, f64::min);
    assert!((0.07..0.08).contains(&gmin), "{gmin}");
    let mut worst: f64 = 0.0;
    for e in &ev {
        for i in 1..e.len() {
            worst =
                worst.max((e.gap_m[i] - (e.gap_m[i - 1] + 0.1 * e.relative_speed_mps[i])).abs());
        }
    }
    assert!(worst < 3e-4, "{worst}");
    // Written and read back: the same events.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("copy.csv");
    write_events(&p, &ev).unwrap();
    assert_eq!(read_events(&p).unwrap(), ev);
}

#[test]
fn real_teryzh_pairs() {
    let Some(data) = real_data() else { return };
    let pairs = read_folder(
        &host::data_dir::teryzh_pairs(&data),
        &TeryzhConfig::default(),
    )
    .unwrap();
    assert_eq!(pairs.len(), 362);
    let triples: BTreeSet<_> = pairs
        .iter()
        .map(|p| (&p.name.period, p.name.follower_id, p.name.leader_id))
        .collect();
    assert_eq!(triples.len(), 336);
    let periods: BTreeSet<_> = pairs.iter().map(|p| p.name.period.as_str()).collect();
    assert_eq!(
        periods.into_iter().collect::<Vec<_>>(),
        vec!["0400pm-0415pm", "0500pm-0515pm", "0515pm-0530pm"]
    );
    // README: 11 leaders are heavy vehicles (leader_length > 25 ft).
    let heavy: BTreeSet<_> = pairs
        .iter()
        .filter(|p| p.leader_length_m > 25.0 * 0.3048)
        .map(|p| (&p.name.period, p.name.leader_id))
        .collect();
    assert_eq!(heavy.len(), 11);
    let merged = merge_pairs(&pairs, 1e-6).unwrap();
    assert_eq!(merged.len(), 338);
    let total: f64 = merged.iter().map(|c| c.event.len() as f64 * 0.1).sum();
    assert!(
        (total - 22_670.0).abs() < 1.0,
        "README: 22,670 s in all; got {total}"
    );
    let durations: Vec<f64> = merged.iter().map(|c| c.event.duration_s()).collect();
    let (lo, hi) = durations
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    assert!(
        lo >= 29.0 && hi <= 171.0,
        "README: 30 to 170 s; got {lo} to {hi}"
    );
    // Read as metres, the feet files are refused, naming a file.
    let metres = TeryzhConfig {
        units: host::leaders::cf_pairs::LengthUnit::Metres,
        ..TeryzhConfig::default()
    };
    let m = format!(
        "{:#}",
        read_folder(&host::data_dir::teryzh_pairs(&data), &metres).unwrap_err()
    );
    assert!(m.contains(".csv:") && m.contains("read as metres"), "{m}");
}

#[test]
fn real_data_build_end_to_end() {
    let Some(data) = real_data() else { return };
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("ds");
    let d = data.display().to_string();
    run_cli(&[
        "headway",
        "data",
        "build",
        "--out",
        dir.to_str().unwrap(),
        "--data",
        &d,
        "--seed",
        "1",
    ])
    .unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("dataset.json")).unwrap()).unwrap();
    eprintln!(
        "distinct {} overlapping_test {} files {} removed {} train {} validation {}",
        json["distinct_events"],
        json["overlapping_test"],
        json["overlap_file_level"]["candidates_with_test_event"],
        json["removed_events"],
        json["train_events"],
        json["validation_events"]
    );
    assert_eq!(json["test_events"], 403);
    assert_eq!(json["candidate_files"], 362);
    assert_eq!(json["distinct_events"], 338);
    // README: 12 test events inside 16 of the 362 files.
    assert_eq!(json["overlap_file_level"]["test_events_found"], 12);
    assert_eq!(json["overlap_file_level"]["candidates_with_test_event"], 16);
    assert_eq!(json["run"]["seed"], 1);
    assert_eq!(json["run"]["config"]["validation_fraction"], 0.15);
    let removed = json["removed_events"].as_u64().unwrap();
    let train = read_events(&dir.join("train.csv")).unwrap();
    let val = read_events(&dir.join("validation.csv")).unwrap();
    assert_eq!(train.len() as u64, json["train_events"].as_u64().unwrap());
    assert_eq!(
        val.len() as u64,
        json["validation_events"].as_u64().unwrap()
    );
    assert_eq!(train.len() as u64 + val.len() as u64 + removed, 338);
    // No follower in both sets; no removed event in either.
    let follower = |id: &str| id.rsplit_once("_l").unwrap().0.to_string();
    let tf: BTreeSet<String> = train.iter().map(|e| follower(&e.id)).collect();
    let vf: BTreeSet<String> = val.iter().map(|e| follower(&e.id)).collect();
    assert!(tf.is_disjoint(&vf));
    let removed_ids: BTreeSet<&str> = json["removed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["candidate_id"].as_str().unwrap())
        .collect();
    assert_eq!(removed_ids.len() as u64, removed);
    assert!(train
        .iter()
        .chain(&val)
        .all(|e| !removed_ids.contains(e.id.as_str())));
    let share = val.len() as f64 / (train.len() + val.len()) as f64;
    assert!((0.10..0.20).contains(&share), "{share}");
}

/// Write a feet pair file: follower and leader speeds `v` ft/s (leader +3),
/// net gap 40 ft + 12 ft per follower id above 10 + a slow wave, from frame `first`.
fn pair_file(dir: &Path, f: u32, l: u32, run: u32, first: usize, n: usize) -> Vec<[f64; 3]> {
    let mut s = String::from(
        "t,x_follower,v_follower,a_follower,x_leader,v_leader,a_leader,leader_length,spacing,dv\n",
    );
    let mut si = Vec::new();
    for i in first..first + n {
        let t = i as f64 * 0.1;
        let vf = 30.0 + 10.0 * (t * 0.2 + f as f64).sin();
        let vl = vf + 3.0;
        let gap = 40.0 + 12.0 * (f as f64 - 10.0) + 10.0 * (t * 0.1).cos();
        let xf = 10.0 + t * 2.0;
        let xl = xf + gap + 15.0;
        s += &format!("{t:.1},{xf},{vf},0,{xl},{vl},0,15,{gap},{}\n", vf - vl);
        si.push([gap * 0.3048, vf * 0.3048, vl * 0.3048]);
    }
    std::fs::write(
        dir.join(format!("ngsim_a-0400pm-0415pm_f{f}_l{l}_{run:05}.csv")),
        s,
    )
    .unwrap();
    si
}

/// A synthetic data folder: 5 pair files (two overlap), one test event cut
/// out of one of them.
fn synthetic_data(root: &Path) {
    let pairs = root.join("ngsim-i80/teryzh-cf-pairs");
    std::fs::create_dir_all(pairs.join("train")).unwrap();
    std::fs::create_dir_all(pairs.join("test")).unwrap();
    let src = pair_file(&pairs.join("train"), 10, 9, 1, 100, 400);
    pair_file(&pairs.join("test"), 10, 9, 2, 300, 400); // overlaps the first
    pair_file(&pairs.join("train"), 11, 10, 3, 100, 400);
    pair_file(&pairs.join("train"), 12, 11, 4, 100, 400);
    pair_file(&pairs.join("train"), 13, 12, 5, 100, 400);
    let test = root.join("ngsim-i80/zhu2020-test");
    std::fs::create_dir_all(&test).unwrap();
    let w = &src[50..250];
    // Measurement noise: ±0.2 m/s, ±0.5 m, alternating.
    let sign = |i: usize| if i & 1 == 0 { 1.0 } else { -1.0 };
    let e = Event {
        id: "0".into(),
        dt: 0.1,
        gap_m: w
            .iter()
            .enumerate()
            .map(|(i, r)| r[0] + 0.5 * sign(i))
            .collect(),
        follower_speed_mps: w
            .iter()
            .enumerate()
            .map(|(i, r)| r[1] + 0.2 * sign(i))
            .collect(),
        relative_speed_mps: w.iter().map(|r| r[2] - r[1]).collect(),
        leader_speed_mps: w
            .iter()
            .enumerate()
            .map(|(i, r)| r[2] + 0.2 * sign(i))
            .collect(),
    };
    write_events(&test.join("events.csv"), &[e]).unwrap();
}

#[test]
fn synthetic_data_build() {
    let root = tempfile::tempdir().unwrap();
    synthetic_data(root.path());
    let out = root.path().join("out");
    let d = root.path().display().to_string();
    run_cli(&[
        "headway",
        "data",
        "build",
        "--out",
        out.to_str().unwrap(),
        "--data",
        &d,
        "--validation-fraction",
        "0.34",
    ])
    .unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(json["test_events"], 1);
    assert_eq!(json["candidate_files"], 5);
    assert_eq!(json["distinct_events"], 4);
    assert_eq!(json["overlapping_test"], 1);
    assert_eq!(json["overlap_file_level"]["candidates_with_test_event"], 1);
    assert_eq!(
        json["removed"][0]["candidate_id"],
        "0400pm-0415pm_f10_l9_t10.0"
    );
    assert_eq!(json["removed"][0]["matches"][0]["offset"], 50);
    assert_eq!(json["train_events"], 2);
    assert_eq!(json["validation_events"], 1);
    let train = read_events(&out.join("train.csv")).unwrap();
    let val = read_events(&out.join("validation.csv")).unwrap();
    assert!(train.iter().chain(&val).all(|e| !e.id.contains("_f10_")));
    // Same seed: the same bytes.
    let out2 = root.path().join("out2");
    run_cli(&[
        "headway",
        "data",
        "build",
        "--out",
        out2.to_str().unwrap(),
        "--data",
        &d,
        "--validation-fraction",
        "0.34",
    ])
    .unwrap();
    for f in ["train.csv", "validation.csv", "dataset.json"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(out2.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn bad_cli_values_name_the_flag() {
    for (flag, v) in [
        ("--validation-fraction", "1.5"),
        ("--validation-fraction", "abc"),
        ("--seed", "x"),
    ] {
        let m = format!(
            "{:#}",
            run_cli(&["headway", "data", "build", "--out", "/tmp/x", flag, v]).unwrap_err()
        );
        assert!(m.contains(flag), "{m}");
    }
    let m = format!("{:#}", run_cli(&["headway", "data", "build"]).unwrap_err());
    assert!(m.contains("--out"), "{m}");
}

#[test]
fn missing_and_empty_data_folders() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let missing = root.path().join("nowhere");
    let m = format!(
        "{:#}",
        run_cli(&[
            "headway",
            "data",
            "build",
            "--out",
            out.to_str().unwrap(),
            "--data",
            missing.to_str().unwrap()
        ])
        .unwrap_err()
    );
    assert!(
        m.contains(missing.to_str().unwrap()) && m.contains("NGSIM"),
        "{m}"
    );
    assert!(!out.exists(), "nothing written");

    // A data folder whose TeRyZh folders are empty.
    synthetic_data(root.path());
    let pairs = root.path().join("ngsim-i80/teryzh-cf-pairs");
    std::fs::remove_dir_all(&pairs).unwrap();
    std::fs::create_dir_all(pairs.join("train")).unwrap();
    let d = root.path().display().to_string();
    let m = format!(
        "{:#}",
        run_cli(&[
            "headway",
            "data",
            "build",
            "--out",
            out.to_str().unwrap(),
            "--data",
            &d
        ])
        .unwrap_err()
    );
    assert!(
        m.contains("no pair files") && m.contains("teryzh-cf-pairs"),
        "{m}"
    );
    assert!(!out.exists(), "nothing written");

    // A missing test file names where it looked.
    std::fs::remove_file(root.path().join("ngsim-i80/zhu2020-test/events.csv")).unwrap();
    let m = format!(
        "{:#}",
        run_cli(&[
            "headway",
            "data",
            "build",
            "--out",
            out.to_str().unwrap(),
            "--data",
            &d
        ])
        .unwrap_err()
    );
    assert!(m.contains("zhu2020-test/events.csv"), "{m}");
}
