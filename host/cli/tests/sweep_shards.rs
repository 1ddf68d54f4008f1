//! `headway sweep` in three shards, each its own process, merges to the
//! same `report.json` as one `headway reproduce` of the same plan.

use std::path::Path;
use std::process::Command;

use headway_rl::model::dev_blob;
use headway_rl::td3::{Policy, Td3Config};
use rand::SeedableRng;

fn headway(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_headway"))
        .args(args)
        .output()
        .expect("run headway");
    assert!(
        out.status.success(),
        "headway {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("report.json")).expect("report.json"))
        .expect("report.json is JSON")
}

#[test]
fn three_shards_merge_to_the_unsharded_report() {
    let tmp = tempfile::tempdir().unwrap();
    // A throwaway (untrained) policy: the float actor and its blob, so that
    // every kind of job (IDM, float, firmware) is planned.
    let pol = tmp.path().join("policy");
    std::fs::create_dir_all(&pol).unwrap();
    let p = Policy::new(
        &Td3Config::default(),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(11),
    )
    .unwrap();
    std::fs::write(
        pol.join("actor.json"),
        serde_json::to_vec(&serde_json::json!({ "policy": p })).unwrap(),
    )
    .unwrap();
    std::fs::write(pol.join("policy.hwp"), dev_blob(&p).unwrap()).unwrap();
    let pol = pol.to_str().unwrap();
    // A subset of the plan keeps the test short in debug builds: IDM and
    // the float policy at T = 1.5 s and one mixture, two seeds each, 20
    // followers, and the fuel runs of the comparison (the firmware
    // controller among them).
    let flags = [
        "--quick",
        "--followers",
        "20",
        "--only",
        "td3-T1.5,idm-T1.5,mix-60,fuel-idm-si,fuel-td3-si,fuel-firmware",
        "--policy-dir",
        pol,
    ];

    let whole = tmp.path().join("whole");
    let mut a = vec!["reproduce", "--out", whole.to_str().unwrap()];
    a.extend(flags);
    headway(&a);

    let sharded = tmp.path().join("sharded");
    let s = sharded.to_str().unwrap();
    let mut a = vec!["sweep", "plan", "--out", s];
    a.extend(flags);
    headway(&a);
    // Merging before every shard ran is an error naming the missing jobs.
    headway(&["sweep", "run", "--plan", s, "--shard", "0/3"]);
    let early = Command::new(env!("CARGO_BIN_EXE_headway"))
        .args(["sweep", "merge", s])
        .output()
        .unwrap();
    assert!(!early.status.success());
    assert!(String::from_utf8_lossy(&early.stderr).contains("missing"));
    let children: Vec<_> = ["1/3", "2/3"]
        .iter()
        .map(|shard| {
            Command::new(env!("CARGO_BIN_EXE_headway"))
                .args(["sweep", "run", "--plan", s, "--shard", shard])
                .spawn()
                .unwrap()
        })
        .collect();
    for mut c in children {
        assert!(c.wait().unwrap().success());
    }
    headway(&["sweep", "merge", s]);

    let (w, m) = (report(&whole), report(&sharded));
    assert_eq!(w, m, "sharded and unsharded report.json differ");
    // The report holds real rows and the RL parts ran.
    let rows = w["rows"].as_array().unwrap();
    let cap = rows
        .iter()
        .find(|r| r["name"] == "RL 0 % (all IDM): capacity")
        .unwrap();
    assert_eq!(cap["paper"], 1596.0);
    // Either measured, or honestly noted (a 20-vehicle platoon can leave no
    // parallelogram inside its window).
    assert!(
        cap["mean"].as_f64().is_some_and(|m| m > 0.0)
            || cap["note"]
                .as_str()
                .is_some_and(|n| n.contains("no FD point")),
        "{cap}"
    );
    let rl = rows
        .iter()
        .find(|r| r["name"] == "RL 100 % (T = 1.5): capacity")
        .unwrap();
    assert!(!rl["note"].to_string().contains("actor.json"), "{rl}");
    assert!(rows.iter().any(|r| r["name"]
        == "fuel gain RL firmware vs IDM, above 50 km/h, pooled"
        && r["mean"].is_number()));
    // Trip level (docs/science.md §7): the gain with its bootstrap
    // interval, the deficit, on the test events and the platoons.
    let row = |name: &str| {
        rows.iter()
            .find(|r| r["name"] == name)
            .unwrap_or_else(|| panic!("no row {name}"))
    };
    let g = row("fuel gain RL vs IDM, whole trips, distance-fair");
    let ci = g["ci95"].as_array().expect("a bootstrap interval");
    assert!(ci[0].as_f64().unwrap() <= g["mean"].as_f64().unwrap());
    assert!(g["note"].as_str().unwrap().contains("seed 19"), "{g}");
    for who in ["RL", "IDM"] {
        assert!(row(&format!("test events, {who}: distance deficit, summed"))["mean"].is_number());
    }
    for p in ["RL 0 % (all IDM)", "RL 100 % (T = 1.5)"] {
        let r = row(&format!(
            "platoons {p} (per seed, all followers): distance deficit, summed"
        ));
        assert_eq!(r["values"].as_array().unwrap().len(), 2, "{r}");
    }
    // Every fuel bin carries its occupancy, its idle-fuel share and the flag.
    let bins = w["fuel_bins"].as_array().unwrap();
    assert!(bins.iter().any(|b| b["source"] == "test events, RL"));
    assert!(bins
        .iter()
        .any(|b| b["source"].as_str().unwrap().starts_with("platoons RL 0 %")));
    for b in bins {
        assert!(b["time_s"].as_f64().unwrap() > 0.0, "{b}");
        assert!(b["share_idle_fuel"].is_number() && b["low_occupancy"].is_boolean());
        assert!(b["cruise_km_per_l"].is_number());
    }
    assert!(w["figures"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f == "fuel_efficiency_platoons.png"));
    for t in w["trends"].as_array().unwrap() {
        assert!(t.get("name").is_some() && t.get("holds").is_some());
    }
    // Wall times live outside report.json.
    assert!(!w.to_string().contains("wall_s"));
    assert!(whole.join("timing.json").is_file());
    // Bad shards are refused with the rule.
    let bad = Command::new(env!("CARGO_BIN_EXE_headway"))
        .args(["sweep", "run", "--plan", s, "--shard", "3/3"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("0 <= I < N"));
}

#[test]
fn without_a_policy_the_idm_parts_run_and_the_report_says_what_was_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // A policy folder that does not exist is an error naming the flag
    // (issue 17: outside the repository every RL part was skipped with
    // exit 0); an empty one skips what needs its files.
    let missing = tmp.path().join("no-such-policy");
    let bad = Command::new(env!("CARGO_BIN_EXE_headway"))
        .args(["reproduce", "--quick", "--only", "idm-T1.5", "--policy-dir"])
        .arg(&missing)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--policy-dir") && err.contains("no-such-policy"),
        "{err}"
    );
    assert!(!out.join("report.json").exists());
    let empty = tmp.path().join("empty-policy");
    std::fs::create_dir_all(&empty).unwrap();
    headway(&[
        "reproduce",
        "--quick",
        "--only",
        "idm-T1.5",
        "--policy-dir",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let r = report(&out);
    let skipped = r["skipped"].to_string();
    assert!(
        skipped.contains("actor.json") && skipped.contains("policy.hwp"),
        "{skipped}"
    );
    let rows = r["rows"].as_array().unwrap();
    let rl = rows
        .iter()
        .find(|r| r["name"] == "RL 100 % (T = 1.5): capacity")
        .unwrap();
    assert!(rl["mean"].is_null() && rl["note"].as_str().unwrap().contains("actor.json"));
    let idm = rows
        .iter()
        .find(|r| r["name"] == "RL 0 % (all IDM): capacity")
        .unwrap();
    assert!(idm["mean"].as_f64().unwrap() > 0.0);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("Skipped in this run"));
}
