//! A small fault matrix through the native ECU on the socketcand bus:
//! tolerated faults stay close to the fault-free run without collision,
//! faults the E2E checks must catch put the ECU in fallback within 3 cycles,
//! every run stays replay-identical and within [-4, 2] m/s².

use headway_hil::ecu::native::Blob;
use headway_hil::fault_matrix::{evaluate, matrix, Expectation, MatrixConfig};
use headway_hil::sim::faults::FaultSpec;
use headway_hil::sim::session::{run_session, EcuKind, SessionConfig};

#[test]
fn small_fault_matrix_meets_the_expectations() {
    let all = headway_tests::ngsim_test_events();
    let events = headway_hil::fault_matrix::sample(&all, 2);
    let blob = Blob::embedded();
    let session = SessionConfig::new(EcuKind::Native);
    let c = MatrixConfig::default();
    let base = run_session(&events, &blob, &session, &FaultSpec::none(), |_| ()).unwrap();
    assert!(base.replay.identical);
    let wanted = [
        "drop_one_radar",
        "delay_1_cycle_both",
        "crc_radar",
        "counter_freeze_radar",
        "out_of_range_radar",
        "out_of_range_ego",
        "stuck_radar",
        "silence_ego",
        "ecu_reset",
        "rogue_flood",
    ];
    let mut seen = 0;
    for (spec, exp) in matrix(&c)
        .into_iter()
        .filter(|(s, _)| wanted.contains(&s.name.as_str()))
    {
        seen += 1;
        let r = run_session(&events, &blob, &session, &spec, |_| ()).unwrap();
        let res = evaluate(&spec, exp, &r, Some(&base), &c);
        eprintln!("{}: {res:?}", spec.name);
        assert!(
            res.replay_identical,
            "{}: the in-process replay reproduces the faulty run",
            spec.name
        );
        assert_eq!(res.accel_bound_violations, 0, "{}", spec.name);
        match exp {
            Expectation::Tolerated => {
                assert!(res.meets_expectation, "{}: {res:?}", spec.name);
                assert_eq!(res.fallback_cycles, 0, "{}", spec.name);
            }
            Expectation::Detected => {
                assert!(res.meets_expectation, "{}: {res:?}", spec.name);
                assert!(res.e2e_reported && res.fallback_cycles > 0, "{}", spec.name);
            }
            Expectation::Measured => {}
        }
        match spec.name.as_str() {
            "rogue_flood" => assert!(
                r.bus_stats.frames
                    >= base.bus_stats.frames
                        + (c.flood_frames_per_cycle * c.window_steps * events.len()) as u64,
                "the rogue frames were on the bus"
            ),
            "ecu_reset" => {
                // The ECU restarted: its alive counter starts over. (The
                // commands need not change: the policy is stateless and the
                // jerk limiter restarts from the measured EgoAccel.)
                let counters = |rows: &[headway_hil::sim::run::StepRow]| -> Vec<Option<u8>> {
                    rows.iter().map(|x| x.command_counter).collect()
                };
                assert_ne!(
                    counters(&r.out.rows),
                    counters(&base.out.rows),
                    "the reset restarted the ECU's alive counter"
                );
                // The rebooted ECU's jerk limiter starts from EgoAccel.
                assert_eq!(res.jerk_violations, 0, "ecu_reset: {res:?}");
            }
            _ => {}
        }
    }
    assert_eq!(seen, wanted.len());
}

/// `ecu_reset` on the QEMU ECU: the QEMU process is restarted at the
/// fault's step of every event, the run is
/// replay-identical, and it gives the native ECU's commands (both reset to
/// a fresh controller); `hil-sim faults` checks every fault before the first
/// run.
#[test]
fn ecu_reset_restarts_the_qemu_ecu_and_matches_the_native_reset() {
    let Some(q) = headway_tests::qemu::config() else {
        return;
    };
    let all = headway_tests::ngsim_test_events();
    let events = headway_hil::fault_matrix::sample(&all, 1);
    let blob = Blob::embedded();
    let c = MatrixConfig::default();
    let mut session = SessionConfig::new(EcuKind::Qemu);
    session.qemu = Some(q);
    let plan = headway_hil::fault_matrix::planned(&c, &session, &["ecu_reset".into()]).unwrap();
    let (spec, _) = plan[0].clone();
    let base = run_session(&events, &blob, &session, &FaultSpec::none(), |_| ()).unwrap();
    let reset = run_session(&events, &blob, &session, &spec, |_| ()).unwrap();
    assert!(
        reset.replay.identical,
        "the replay reproduces the QEMU reset"
    );
    assert_eq!(base.ecu_resets, 0);
    assert_eq!(
        reset.ecu_resets,
        events.len() as u64,
        "one QEMU restart per event"
    );
    let native = run_session(
        &events,
        &blob,
        &SessionConfig::new(EcuKind::Native),
        &spec,
        |_| (),
    )
    .unwrap();
    assert_eq!(native.ecu_resets, events.len() as u64);
    let cmds = |r: &headway_hil::sim::session::SessionResult| -> Vec<Option<f64>> {
        r.out.rows.iter().map(|row| row.accel_cmd_mps2).collect()
    };
    assert_eq!(cmds(&reset), cmds(&native));
}
