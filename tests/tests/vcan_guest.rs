//! The host side of `cargo xtask vcan`: the results the Linux guest sent
//! back (`HEADWAY_VCAN_RESULTS`, a folder with `run-socketcan/`,
//! `run-socketcand/`, `faults-socketcan/`, `faults-socketcand/`; see
//! `xtask/src/vcan/steps.sh`), checked here:
//! - the closed loop on `socketcan:vcan0` with the native ECU: no collision,
//!   every command equal to the in-process replay, every row (commands
//!   included) equal to the same events' run on the socketcand bus;
//! - its candump log of vcan0, decoded by cantools with `firmware/headway.dbc`
//!   (python-can's `CanutilsLogReader`), holds every cycle's frames with the
//!   values of the rows;
//! - the bus-level faults (loss, delay, duplicates, silence) on vcan0 give
//!   the results of the socketcand bus and meet the same expectations.
//!
//! Ignored in a plain `cargo test` (the results exist only after a guest
//! run); `cargo xtask vcan` runs them with `--ignored`.

use std::path::PathBuf;

use headway_hil::fault_matrix::{Expectation, FaultsReport};
use headway_hil::sim::faults::FaultKind;
use headway_hil::sim::output::HilReport;

const DBC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware/headway.dbc");

fn results() -> PathBuf {
    let dir = std::env::var_os("HEADWAY_VCAN_RESULTS")
        .map(PathBuf::from)
        .expect("HEADWAY_VCAN_RESULTS is unset: these tests check a guest run's results; run `cargo xtask vcan`");
    assert!(
        dir.is_dir(),
        "HEADWAY_VCAN_RESULTS={}: no such folder",
        dir.display()
    );
    dir
}

fn read_json<T: serde::de::DeserializeOwned>(rel: &str) -> T {
    let p = results().join(rel);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
#[ignore = "checks a guest run's results: `cargo xtask vcan`"]
fn the_closed_loop_on_vcan0_equals_the_socketcand_run_and_cantools_decodes_its_log() {
    let vcan: HilReport = read_json("run-socketcan/hil.json");
    let tcp: HilReport = read_json("run-socketcand/hil.json");
    assert_eq!(
        vcan.run.config["bus"], "socketcan:vcan0",
        "the run was on vcan0"
    );
    assert!(
        tcp.run.config["bus"].is_null(),
        "the other on its own socketcand bus"
    );
    assert!(vcan.metrics.events >= 2, "{} events", vcan.metrics.events);
    assert_eq!(vcan.metrics.collisions, 0);
    assert!(vcan.replay_identical, "{:?}", vcan.replay);
    assert_eq!(vcan.replay.compared, vcan.cycles);
    assert!(tcp.replay_identical);
    assert!(
        vcan.metrics.active_cycles > vcan.metrics.steps * 9 / 10,
        "{:?}",
        vcan.metrics
    );
    // The transports are interchangeable: the same rows, commands included.
    assert_eq!(vcan.rows.len(), tcp.rows.len());
    if let Some(i) = (0..vcan.rows.len()).find(|&i| vcan.rows[i] != tcp.rows[i]) {
        panic!(
            "row {i} on vcan0 differs from the socketcand run's:\n{:?}\n{:?}",
            vcan.rows[i], tcp.rows[i]
        );
    }
    assert_eq!(vcan.metrics, tcp.metrics);
    assert_eq!(vcan.cycles, tcp.cycles);
    assert_eq!(
        vcan.bus.frames, tcp.bus.frames,
        "as many frames on either bus"
    );

    // The candump log of vcan0, decoded by cantools.
    let log = results().join("run-socketcan/bus.log");
    let Some(out) = headway_tests::run_py_script(
        "hil_logger.py",
        &["decode-candump".as_ref(), DBC.as_ref(), log.as_os_str()],
        "cantools decode of the vcan0 candump log",
        "python-can, cantools",
    ) else {
        return;
    };
    let dec: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(dec["channels"], serde_json::json!(["vcan0"]));
    let items = dec["log"].as_array().unwrap();
    assert_eq!(
        items.len() as u64,
        vcan.bus.frames,
        "every frame on vcan0 is in the log"
    );
    let of = |name: &str| {
        items
            .iter()
            .filter(|i| i["name"] == name)
            .collect::<Vec<_>>()
    };
    let (cmds, radar, ego) = (of("AccelCommand"), of("RadarTarget"), of("EgoMotion"));
    assert_eq!(cmds.len(), vcan.cycles, "one AccelCommand per cycle");
    assert_eq!(radar.len(), vcan.cycles);
    assert_eq!(ego.len(), vcan.cycles);
    assert!(!of("EcuStatus").is_empty());
    // Cycles in order: per event, the settle cycles, then one per row.
    let settle = vcan.run.config["run"]["settle_cycles"].as_u64().unwrap() as usize;
    let mut cycle = 0;
    let mut last_event = None;
    let s = |v: &serde_json::Value, n: &str| v["signals"][n].as_f64().unwrap();
    for row in &vcan.rows {
        if last_event != Some(&row.event) {
            cycle += settle;
            last_event = Some(&row.event);
        }
        let (c, r, e) = (cmds[cycle], radar[cycle], ego[cycle]);
        assert!(
            close(s(c, "AccelCmd"), row.accel_cmd_mps2.unwrap()),
            "event {} step {}",
            row.event,
            row.step
        );
        assert_eq!(s(c, "Mode") as u8, row.mode.unwrap());
        assert_eq!(s(c, "Faults") as u16, row.faults.unwrap());
        assert_eq!(s(c, "Counter") as u8, row.command_counter.unwrap());
        assert!(close(s(r, "Gap"), row.sent_gap_m.unwrap()));
        assert!(close(s(r, "RelSpeed"), row.sent_rel_speed_mps.unwrap()));
        assert!(close(s(e, "EgoSpeed"), row.sent_ego_speed_mps.unwrap()));
        assert!(close(s(e, "EgoAccel"), row.sent_ego_accel_mps2.unwrap()));
        assert!(close(s(e, "TimeGap"), row.sent_time_gap_s.unwrap()));
        cycle += 1;
    }
    assert_eq!(cycle, vcan.cycles, "every cycle accounted for");
}

#[test]
#[ignore = "checks a guest run's results: `cargo xtask vcan`"]
fn the_bus_level_faults_on_vcan0_meet_the_expectations_of_the_socketcand_bus() {
    let vcan: FaultsReport = read_json("faults-socketcan/faults.json");
    let tcp: FaultsReport = read_json("faults-socketcand/faults.json");
    assert_eq!(vcan.run.config["session"]["bus"], "socketcan:vcan0");
    assert!(tcp.run.config["session"]["bus"].is_null());
    assert_eq!(vcan.sample_events, tcp.sample_events);
    assert!(vcan.sample_events.len() >= 2);
    let names = |r: &FaultsReport| {
        r.faults
            .iter()
            .map(|f| f.fault.name.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&vcan), names(&tcp));
    // Every bus-level kind of the matrix ran: loss, delay, duplicates, silence.
    let has = |p: fn(&FaultKind) -> bool| vcan.faults.iter().any(|f| p(&f.fault.kind));
    assert!(
        has(|k| matches!(k, FaultKind::Drop { rate } if *rate >= 1.0)),
        "single loss"
    );
    assert!(
        has(|k| matches!(k, FaultKind::Drop { rate } if *rate < 1.0)),
        "random loss"
    );
    assert!(has(|k| matches!(k, FaultKind::Delay { .. })));
    assert!(has(|k| matches!(k, FaultKind::Duplicate)));
    assert!(has(|k| matches!(k, FaultKind::Silence)));
    let mut checked = 0;
    for (a, b) in vcan.faults.iter().zip(&tcp.faults) {
        let name = &a.fault.name;
        assert!(a.replay_identical, "{name}: replay identical on vcan0");
        assert_eq!(a.accel_bound_violations, 0, "{name}");
        assert_eq!(a.jerk_violations, 0, "{name}");
        if a.expectation != Expectation::Measured {
            assert!(a.meets_expectation, "{name} on vcan0: {a:?}");
            checked += 1;
        }
        assert_eq!(a.meets_expectation, b.meets_expectation, "{name}");
        // The same figures as on socketcand (lockstep: deterministic).
        assert_eq!(
            (
                a.collisions,
                a.fallback_cycles,
                a.input_lost_cycles,
                a.detection_latency_cycles,
                a.detected_events
            ),
            (
                b.collisions,
                b.fallback_cycles,
                b.input_lost_cycles,
                b.detection_latency_cycles,
                b.detected_events
            ),
            "{name}"
        );
        assert_eq!(
            (a.e2e_reported, a.rx_errors),
            (b.e2e_reported, b.rx_errors),
            "{name}"
        );
        assert_eq!(a.max_accel_dev_mps2, b.max_accel_dev_mps2, "{name}");
        assert_eq!(a.min_gap_m, b.min_gap_m, "{name}");
    }
    assert!(
        checked >= 6,
        "tolerated and detected faults among them ({checked})"
    );
}
