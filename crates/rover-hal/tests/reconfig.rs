//! The reconfiguration controller: scripted verdict sequences and their actions.

use std::time::Duration;

use rover_hal::Error;
use rover_hal::gait::{BuiltinGait, CyclePose, LegCycle, Phase};
use rover_hal::reconfig::{Action, Cause, Mode, ReconfigController, ReconfigParams};
use terrain_core::motion::{Verdict, VerdictKind};

const SPEED: f32 = 0.4;

fn params() -> ReconfigParams {
    ReconfigParams {
        drive_speed: SPEED,
        stop_settle_s: 2.0,
        settle_s: 1.0,
        max_deployments: 3,
        leg_cycles_per_deployment: 1,
        drive_refresh_s: 0.0,
        confirm_stuck_s: 0.0,
        escalation_cycles: 0,
        restall_window_s: 0.0,
        restall_confirm_s: 0.0,
        mobility_confirm_s: 0.0,
    }
}

/// deploy 0 (1 s), steps 1-2 (2 s, 3 s), retract 3 (1 s): 7 s in all.
fn small_cycle() -> LegCycle {
    let p = |pose, phase, s| CyclePose {
        pose,
        phase,
        duration: Duration::from_secs(s),
    };
    LegCycle::new(vec![
        p(0, Phase::Deploy, 1),
        p(1, Phase::Step, 2),
        p(2, Phase::Step, 3),
        p(3, Phase::Retract, 1),
    ])
    .unwrap()
}

/// A controller without confirmation time (the thesis: the first Stuck verdict deploys), so
/// that the scripted sequences below test the state machine itself; the confirmation has tests
/// of its own at the end.
fn ctl(params: ReconfigParams) -> ReconfigController {
    ReconfigController::new(params, small_cycle())
        .unwrap()
        .with_confirm_stuck_s(0.0)
        .unwrap()
}

fn verdict(c: &mut ReconfigController, kind: VerdictKind, t: f64) -> Vec<Action> {
    c.on_verdict(&Verdict::new(kind, t)).unwrap()
}

fn secs(s: u64) -> Duration {
    Duration::from_secs(s)
}

/// Plays a whole leg cycle of `small_cycle` after a Stuck verdict at `t`; returns the time
/// driving resumed.
fn play_cycle(c: &mut ReconfigController, t: f64) -> f64 {
    assert_eq!(verdict(c, VerdictKind::Stuck, t), [Action::StopWheels]);
    assert_eq!(
        c.tick(t + 2.0).unwrap(),
        [Action::DeployLegs {
            pose: 0,
            duration: secs(1)
        }]
    );
    assert_eq!(
        c.tick(t + 3.0).unwrap(),
        [Action::GaitStep {
            pose: 1,
            duration: secs(2)
        }]
    );
    assert_eq!(
        c.tick(t + 5.0).unwrap(),
        [Action::GaitStep {
            pose: 2,
            duration: secs(3)
        }]
    );
    assert_eq!(
        c.tick(t + 8.0).unwrap(),
        [Action::RetractLegs {
            pose: 3,
            duration: secs(1)
        }]
    );
    assert_eq!(
        c.tick(t + 9.0).unwrap(),
        [Action::ResetDetector, Action::Drive { speed: SPEED }]
    );
    t + 9.0
}

#[test]
fn stuck_stops_deploys_steps_retracts_and_drives() {
    let mut c = ctl(params());
    assert_eq!(c.mode(), Mode::Idle);
    assert_eq!(
        c.start(0.0).unwrap(),
        [Action::ResetDetector, Action::Drive { speed: SPEED }]
    );
    assert_eq!(c.mode(), Mode::Driving);
    assert!(verdict(&mut c, VerdictKind::Moving, 5.0).is_empty());
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 10.0),
        [Action::StopWheels]
    );
    assert_eq!(c.mode(), Mode::StoppingWheels);
    assert_eq!(c.failed_deployments(), 1);
    // The wheels get 2 s; nothing moves before that.
    assert!(c.tick(11.999).unwrap().is_empty());
    assert_eq!(
        c.tick(12.0).unwrap(),
        [Action::DeployLegs {
            pose: 0,
            duration: secs(1)
        }]
    );
    assert_eq!(c.mode(), Mode::Deploying);
    assert_eq!(c.current_pose(), Some(0));
    assert!(c.tick(12.5).unwrap().is_empty());
    assert_eq!(
        c.tick(13.0).unwrap(),
        [Action::GaitStep {
            pose: 1,
            duration: secs(2)
        }]
    );
    assert_eq!(c.mode(), Mode::Stepping);
    assert_eq!(
        c.tick(15.0).unwrap(),
        [Action::GaitStep {
            pose: 2,
            duration: secs(3)
        }]
    );
    assert!(c.tick(17.9).unwrap().is_empty());
    assert_eq!(
        c.tick(18.0).unwrap(),
        [Action::RetractLegs {
            pose: 3,
            duration: secs(1)
        }]
    );
    assert_eq!(c.mode(), Mode::Retracting);
    assert_eq!(
        c.tick(19.0).unwrap(),
        [Action::ResetDetector, Action::Drive { speed: SPEED }]
    );
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(c.current_pose(), None);

    let log = c.transitions();
    let modes: Vec<(Mode, Mode)> = log.iter().map(|t| (t.from, t.to)).collect();
    assert_eq!(
        modes,
        [
            (Mode::Idle, Mode::Driving),
            (Mode::Driving, Mode::StoppingWheels),
            (Mode::StoppingWheels, Mode::Deploying),
            (Mode::Deploying, Mode::Stepping),
            (Mode::Stepping, Mode::Retracting),
            (Mode::Retracting, Mode::Driving),
        ]
    );
    assert_eq!(log[0].cause, Cause::Started);
    assert_eq!(
        log[1].cause,
        Cause::Stuck {
            verdict_time: 10.0,
            deployment: 1,
            cycles: 1
        }
    );
    assert_eq!(log[2].cause, Cause::WheelsStopped);
    assert_eq!(log[3].cause, Cause::LegsDeployed);
    assert_eq!(log[4].cause, Cause::StepsDone);
    assert_eq!(log[5].cause, Cause::LegsRetracted);
    let times: Vec<f64> = log.iter().map(|t| t.time).collect();
    assert_eq!(times, [0.0, 10.0, 12.0, 13.0, 18.0, 19.0]);
    assert!(log[1].to_string().contains("stuck"), "{}", log[1]);
}

#[test]
fn the_six_leg_gait_plays_every_pose_in_order() {
    let gait = BuiltinGait::SixLeg.load().unwrap();
    let mut c = ReconfigController::new(params(), gait.leg_cycle())
        .unwrap()
        .with_confirm_stuck_s(0.0)
        .unwrap();
    c.start(0.0).unwrap();
    verdict(&mut c, VerdictKind::Stuck, 3.0);
    let mut played = Vec::new();
    let mut t = 3.0;
    // Tick every 0.25 s until driving again; collect the leg actions.
    while c.mode() != Mode::Driving {
        t += 0.25;
        for a in c.tick(t).unwrap() {
            if let Some((pose, d)) = a.pose() {
                assert_eq!(d, gait.poses()[pose].duration);
                let want_variant = match gait.poses()[pose].phase {
                    Phase::Deploy => matches!(a, Action::DeployLegs { .. }),
                    Phase::Step => matches!(a, Action::GaitStep { .. }),
                    Phase::Retract => matches!(a, Action::RetractLegs { .. }),
                    Phase::Initial => false,
                };
                assert!(want_variant, "{a:?}");
                played.push(pose);
            }
        }
        assert!(t < 100.0, "never got back to the wheels");
    }
    assert_eq!(played, (0..17).collect::<Vec<_>>());
    // 2 s stop + 40 s of poses.
    assert_eq!(t, 3.0 + 2.0 + 40.0);
}

#[test]
fn n_deployments_without_mobility_give_up() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    let mut t = 10.0;
    for n in 1..=3 {
        let resumed = play_cycle(&mut c, t);
        assert_eq!(c.failed_deployments(), n);
        // Still stuck after the settle time.
        t = resumed + 5.0;
    }
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, t),
        [Action::StopWheels, Action::GiveUp { deployments: 3 }]
    );
    assert_eq!(c.mode(), Mode::GaveUp);
    let last = c.transitions().last().unwrap();
    assert_eq!(
        last.cause,
        Cause::ProgressDiscontinued {
            verdict_time: t,
            deployments: 3
        }
    );
    assert!(last.cause.to_string().contains("progress was discontinued"));
    assert_eq!(c.total_deployments(), 3);
    // Nothing moves any more.
    for (i, kind) in [
        VerdictKind::Stuck,
        VerdictKind::Moving,
        VerdictKind::Unknown,
    ]
    .into_iter()
    .enumerate()
    {
        assert!(verdict(&mut c, kind, t + 1.0 + i as f64).is_empty());
    }
    assert!(c.tick(t + 100.0).unwrap().is_empty());
    // Restarting drives again with a fresh count.
    assert_eq!(
        c.start(t + 200.0).unwrap(),
        [Action::ResetDetector, Action::Drive { speed: SPEED }]
    );
    assert_eq!(c.failed_deployments(), 0);
}

#[test]
fn unknown_never_deploys_the_legs() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    for i in 0..1000 {
        assert!(verdict(&mut c, VerdictKind::Unknown, 1.0 + i as f64 * 0.1).is_empty());
    }
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(c.transitions().len(), 1);
    // With a drive refresh, Unknown gives only drive commands.
    let mut c = ctl(ReconfigParams {
        drive_refresh_s: 0.5,
        ..params()
    });
    c.start(0.0).unwrap();
    let mut drives = 0;
    for i in 1..=80 {
        for a in verdict(&mut c, VerdictKind::Unknown, i as f64 * 0.125) {
            assert_eq!(a, Action::Drive { speed: SPEED });
            drives += 1;
        }
    }
    // 10 s of verdicts, a refresh every 0.5 s.
    assert_eq!(drives, 20);
}

#[test]
fn moving_after_a_reconfiguration_resets_the_count() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    let t = play_cycle(&mut c, 10.0);
    let t = play_cycle(&mut c, t + 2.0);
    assert_eq!(c.failed_deployments(), 2);
    assert!(verdict(&mut c, VerdictKind::Moving, t + 3.0).is_empty());
    assert_eq!(c.failed_deployments(), 0);
    let last = c.transitions().last().unwrap();
    assert_eq!((last.from, last.to), (Mode::Driving, Mode::Driving));
    assert_eq!(
        last.cause,
        Cause::MobilityRegained {
            verdict_time: t + 3.0,
            after: 2
        }
    );
    // A second Moving logs nothing more.
    let n = c.transitions().len();
    verdict(&mut c, VerdictKind::Moving, t + 4.0);
    assert_eq!(c.transitions().len(), n);
    // The full allowance of deployments is available again.
    let mut t = t + 5.0;
    for _ in 0..3 {
        t = play_cycle(&mut c, t) + 2.0;
    }
    assert_eq!(c.failed_deployments(), 3);
    assert_eq!(c.total_deployments(), 5);
    assert!(matches!(
        verdict(&mut c, VerdictKind::Stuck, t)[..],
        [Action::StopWheels, Action::GiveUp { deployments: 3 }]
    ));
}

#[test]
fn verdicts_within_the_settle_time_or_during_the_legs_are_ignored() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    // Settle after start: frames before 1.0 s do not count.
    assert!(verdict(&mut c, VerdictKind::Stuck, 0.5).is_empty());
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 10.0),
        [Action::StopWheels]
    );
    // Stuck while the legs work: ignored.
    assert!(verdict(&mut c, VerdictKind::Stuck, 11.0).is_empty());
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 12.0),
        [Action::DeployLegs {
            pose: 0,
            duration: secs(1)
        }]
    );
    assert_eq!(c.failed_deployments(), 1);
    for t in [13.0, 15.0, 18.0] {
        let a = c.tick(t).unwrap();
        assert_eq!(a.len(), 1);
    }
    assert_eq!(c.tick(19.0).unwrap().len(), 2);
    // A frame captured before the end of the cycle, delivered late: ignored.
    assert!(verdict(&mut c, VerdictKind::Stuck, 16.0).is_empty());
    // Within the 1 s settle: ignored.
    assert!(verdict(&mut c, VerdictKind::Stuck, 19.9).is_empty());
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 20.0),
        [Action::StopWheels]
    );
    assert_eq!(c.failed_deployments(), 2);
}

#[test]
fn a_late_tick_plays_the_next_pose_without_skipping() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    verdict(&mut c, VerdictKind::Stuck, 1.0);
    assert_eq!(
        c.tick(100.0).unwrap(),
        [Action::DeployLegs {
            pose: 0,
            duration: secs(1)
        }]
    );
    assert_eq!(
        c.tick(500.0).unwrap(),
        [Action::GaitStep {
            pose: 1,
            duration: secs(2)
        }]
    );
    // The next pose is timed from when this one was sent.
    assert!(c.tick(501.0).unwrap().is_empty());
    assert_eq!(
        c.tick(502.0).unwrap(),
        [Action::GaitStep {
            pose: 2,
            duration: secs(3)
        }]
    );
}

#[test]
fn gait_progress_advances_early_and_stale_reports_are_ignored() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    verdict(&mut c, VerdictKind::Stuck, 1.0);
    c.tick(3.0).unwrap(); // pose 0 out
    // A report for a pose that is not playing changes nothing.
    assert!(c.on_gait_progress(3.1, 2).unwrap().is_empty());
    assert_eq!(c.current_pose(), Some(0));
    assert_eq!(
        c.on_gait_progress(3.2, 0).unwrap(),
        [Action::GaitStep {
            pose: 1,
            duration: secs(2)
        }]
    );
    // The same report again is now stale.
    assert!(c.on_gait_progress(3.3, 0).unwrap().is_empty());
    assert_eq!(
        c.on_gait_progress(3.4, 1).unwrap(),
        [Action::GaitStep {
            pose: 2,
            duration: secs(3)
        }]
    );
    assert_eq!(
        c.on_gait_progress(3.5, 2).unwrap(),
        [Action::RetractLegs {
            pose: 3,
            duration: secs(1)
        }]
    );
    assert_eq!(
        c.on_gait_progress(3.6, 3).unwrap(),
        [Action::ResetDetector, Action::Drive { speed: SPEED }]
    );
    // Reports while driving do nothing.
    assert!(c.on_gait_progress(3.7, 3).unwrap().is_empty());
}

#[test]
fn several_leg_cycles_per_deployment_stop_the_wheels_each_time() {
    // The Java plays stop, stand, steps, push and return 3 times per deployment.
    let mut c = ctl(ReconfigParams {
        leg_cycles_per_deployment: 3,
        ..params()
    });
    c.start(0.0).unwrap();
    let mut actions = verdict(&mut c, VerdictKind::Stuck, 5.0);
    let mut t = 5.0;
    while c.mode() != Mode::Driving {
        t += 0.5;
        actions.extend(c.tick(t).unwrap());
    }
    let stops = actions.iter().filter(|a| **a == Action::StopWheels).count();
    let poses: Vec<usize> = actions
        .iter()
        .filter_map(|a| a.pose().map(|p| p.0))
        .collect();
    assert_eq!(stops, 3);
    assert_eq!(poses, [0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3]);
    assert_eq!(t, 5.0 + 3.0 * (2.0 + 7.0));
    assert_eq!(c.failed_deployments(), 1);
    let cycles: Vec<u32> = c
        .transitions()
        .iter()
        .filter_map(|tr| match tr.cause {
            Cause::NextLegCycle { cycle } => Some(cycle),
            _ => None,
        })
        .collect();
    assert_eq!(cycles, [2, 3]);
}

#[test]
fn zero_stop_settle_deploys_in_the_same_call() {
    let mut c = ctl(ReconfigParams {
        stop_settle_s: 0.0,
        ..params()
    });
    c.start(0.0).unwrap();
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 5.0),
        [
            Action::StopWheels,
            Action::DeployLegs {
                pose: 0,
                duration: secs(1)
            }
        ]
    );
}

#[test]
fn halt_stops_the_wheels_from_any_mode() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    verdict(&mut c, VerdictKind::Stuck, 5.0);
    c.tick(7.0).unwrap();
    assert_eq!(c.mode(), Mode::Deploying);
    assert_eq!(c.halt(7.5).unwrap(), [Action::StopWheels]);
    assert_eq!(c.mode(), Mode::Halted);
    assert!(c.halt(7.6).unwrap().is_empty());
    assert!(c.tick(100.0).unwrap().is_empty());
    assert!(verdict(&mut c, VerdictKind::Stuck, 101.0).is_empty());
    assert_eq!(c.transitions().last().unwrap().cause, Cause::Halted);
    assert_eq!(c.start(102.0).unwrap().len(), 2);
    // start while running does nothing.
    assert!(c.start(103.0).unwrap().is_empty());
}

#[test]
fn time_that_goes_back_is_held_at_the_latest_time() {
    let mut c = ctl(params());
    c.start(10.0).unwrap();
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 20.0),
        [Action::StopWheels]
    );
    // A tick from an earlier clock reading does not rewind the stop settle.
    assert!(c.tick(5.0).unwrap().is_empty());
    assert_eq!(c.tick(22.0).unwrap().len(), 1);
}

#[test]
fn non_finite_times_and_bad_params_are_typed_errors() {
    let mut c = ctl(params());
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(c.start(t), Err(Error::InvalidArgument { .. })));
        assert!(matches!(c.tick(t), Err(Error::InvalidArgument { .. })));
        assert!(matches!(c.halt(t), Err(Error::InvalidArgument { .. })));
        assert!(matches!(
            c.on_gait_progress(t, 0),
            Err(Error::InvalidArgument { .. })
        ));
        assert!(matches!(
            c.on_verdict(&Verdict::new(VerdictKind::Stuck, t)),
            Err(Error::InvalidArgument { .. })
        ));
    }
    assert_eq!(c.mode(), Mode::Idle);
    let bad: [(ReconfigParams, &str); 16] = [
        (
            ReconfigParams {
                drive_speed: 0.0,
                ..params()
            },
            "drive_speed",
        ),
        (
            ReconfigParams {
                drive_speed: 1.5,
                ..params()
            },
            "drive_speed",
        ),
        (
            ReconfigParams {
                drive_speed: f32::NAN,
                ..params()
            },
            "drive_speed",
        ),
        (
            ReconfigParams {
                stop_settle_s: -1.0,
                ..params()
            },
            "stop_settle_s",
        ),
        (
            ReconfigParams {
                settle_s: f64::NAN,
                ..params()
            },
            "settle_s",
        ),
        (
            ReconfigParams {
                drive_refresh_s: f64::INFINITY,
                ..params()
            },
            "drive_refresh_s",
        ),
        (
            ReconfigParams {
                max_deployments: 0,
                ..params()
            },
            "max_deployments",
        ),
        (
            ReconfigParams {
                leg_cycles_per_deployment: 0,
                ..params()
            },
            "leg_cycles_per_deployment",
        ),
        (
            ReconfigParams {
                leg_cycles_per_deployment: 3,
                escalation_cycles: u32::MAX,
                ..params()
            },
            "escalation_cycles",
        ),
        (
            ReconfigParams {
                restall_window_s: -1.0,
                ..params()
            },
            "restall_window_s",
        ),
        (
            ReconfigParams {
                restall_window_s: f64::INFINITY,
                ..params()
            },
            "restall_window_s",
        ),
        (
            ReconfigParams {
                restall_confirm_s: f64::NAN,
                ..params()
            },
            "restall_confirm_s",
        ),
        (
            ReconfigParams {
                restall_confirm_s: -0.5,
                ..params()
            },
            "restall_confirm_s",
        ),
        (
            ReconfigParams {
                mobility_confirm_s: -0.1,
                ..params()
            },
            "mobility_confirm_s",
        ),
        (
            ReconfigParams {
                mobility_confirm_s: f64::NAN,
                ..params()
            },
            "mobility_confirm_s",
        ),
        (
            ReconfigParams {
                mobility_confirm_s: f64::INFINITY,
                ..params()
            },
            "mobility_confirm_s",
        ),
    ];
    for (p, field) in bad {
        let e = ReconfigController::new(p, small_cycle()).unwrap_err();
        assert!(matches!(e, Error::Config(_)));
        assert!(e.to_string().contains(field), "{e}");
    }
    ReconfigParams::default().validate().unwrap();
    assert_eq!(ReconfigParams::default().max_deployments, 8);
}

#[test]
fn leg_cycles_are_checked() {
    let p = |phase| CyclePose {
        pose: 0,
        phase,
        duration: secs(1),
    };
    assert!(LegCycle::new(vec![]).is_err());
    assert!(LegCycle::new(vec![p(Phase::Deploy)]).is_err());
    assert!(LegCycle::new(vec![p(Phase::Step), p(Phase::Deploy)]).is_err());
    assert!(LegCycle::new(vec![p(Phase::Initial), p(Phase::Step)]).is_err());
    let long = CyclePose {
        duration: secs(70),
        ..p(Phase::Step)
    };
    assert!(LegCycle::new(vec![long]).is_err());
    let ok = LegCycle::new(vec![p(Phase::Step), p(Phase::Retract)]).unwrap();
    assert!(ok.deploy().is_empty());
    assert_eq!(ok.retract().len(), 1);
}

#[test]
fn take_transitions_drains_the_log() {
    let mut c = ctl(params());
    c.start(0.0).unwrap();
    verdict(&mut c, VerdictKind::Stuck, 5.0);
    let taken = c.take_transitions();
    assert_eq!(taken.len(), 2);
    assert!(c.transitions().is_empty());
}

// ---- Confirmation of Stuck verdicts (debounce) ---------------------------------------------

fn confirming(seconds: f64) -> ReconfigController {
    let mut c = ReconfigController::new(params(), small_cycle())
        .unwrap()
        .with_confirm_stuck_s(seconds)
        .unwrap();
    c.start(0.0).unwrap();
    c
}

#[test]
fn the_default_confirmation_is_four_seconds() {
    let c = ReconfigController::new(ReconfigParams::default(), small_cycle()).unwrap();
    assert_eq!(c.confirm_stuck_s(), 4.0);
    assert_eq!(ReconfigParams::default().confirm_stuck_s, 4.0);
    // the parameter, when given, is what the controller uses
    let c = ReconfigController::new(params(), small_cycle()).unwrap();
    assert_eq!(c.confirm_stuck_s(), 0.0);
    assert_eq!(rover_hal::reconfig::DEFAULT_CONFIRM_STUCK_S, 4.0);
    assert_eq!(rover_hal::reconfig::STUCK_GAP_FRACTION, 0.1);
}

#[test]
fn a_single_stuck_blip_does_not_deploy() {
    let mut c = confirming(1.5);
    // 10 fps while driving: one Stuck frame among Moving ones, several times.
    let mut t: f64 = 2.0;
    for blip in [5.0, 9.3, 20.0] {
        while t < blip + 3.0 {
            let kind = if (t - blip).abs() < 1e-9 {
                VerdictKind::Stuck
            } else {
                VerdictKind::Moving
            };
            let actions = verdict(&mut c, kind, t);
            assert!(
                !actions.contains(&Action::StopWheels),
                "{kind:?} at {t}: {actions:?}"
            );
            t = ((t + 0.1) * 10.0).round() / 10.0;
        }
    }
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(c.total_deployments(), 0);
    assert_eq!(c.stuck_since(), None, "a Moving verdict ended the run");
}

#[test]
fn a_held_stuck_deploys_after_the_confirmation_time() {
    let mut c = confirming(1.5);
    assert!(verdict(&mut c, VerdictKind::Moving, 9.9).is_empty());
    // Stuck from 10.0 s on, at 10 fps: nothing until 11.5 s, then the wheels stop.
    for i in 0..15 {
        let t = 10.0 + f64::from(i) * 0.1;
        assert!(verdict(&mut c, VerdictKind::Stuck, t).is_empty(), "at {t}");
        assert_eq!(c.mode(), Mode::Driving);
        assert_eq!(c.stuck_since(), Some(10.0));
    }
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 11.5),
        [Action::StopWheels]
    );
    assert_eq!(c.mode(), Mode::StoppingWheels);
    assert_eq!(c.stuck_since(), None);
    let t = c.transitions().last().unwrap();
    assert_eq!(
        t.cause,
        Cause::Stuck {
            verdict_time: 11.5,
            deployment: 1,
            cycles: 1
        }
    );
    // The rest of the cycle is unchanged: the legs go out after the stop's settle time.
    assert!(matches!(
        c.tick(13.5).unwrap()[..],
        [Action::DeployLegs { pose: 0, .. }]
    ));
}

#[test]
fn moving_or_unknown_breaks_the_run_and_the_count_starts_again() {
    // Confirmation 2 s: gaps up to 0.2 s are ridden out, longer ones break the run.
    for breaker in [VerdictKind::Moving, VerdictKind::Unknown] {
        let mut c = confirming(2.0);
        assert!(verdict(&mut c, VerdictKind::Stuck, 10.0).is_empty());
        assert!(verdict(&mut c, VerdictKind::Stuck, 11.5).is_empty());
        assert!(verdict(&mut c, breaker, 11.6).is_empty());
        assert_eq!(c.stuck_since(), Some(10.0), "a 0.1 s flicker");
        assert!(verdict(&mut c, breaker, 11.65).is_empty());
        assert_eq!(c.stuck_since(), Some(10.0), "0.15 s after the last Stuck");
        assert!(verdict(&mut c, breaker, 11.75).is_empty());
        assert_eq!(c.stuck_since(), None, "{breaker:?}: 0.25 s without Stuck");
        // 12.1 s is 2.1 s after the first Stuck, but the run restarted at 11.9.
        assert!(verdict(&mut c, VerdictKind::Stuck, 11.9).is_empty());
        assert!(verdict(&mut c, VerdictKind::Stuck, 13.8).is_empty());
        assert_eq!(c.mode(), Mode::Driving, "{breaker:?}");
        assert_eq!(
            verdict(&mut c, VerdictKind::Stuck, 13.9),
            [Action::StopWheels]
        );
    }
}

#[test]
fn a_short_flicker_does_not_break_a_held_stuck() {
    // Confirmation 4 s, 10 fps, one Moving frame every second: the stop comes 4 s after the
    // first Stuck verdict all the same.
    let mut c = confirming(4.0);
    let mut stopped_at = None;
    for i in 0..60 {
        let t = 10.0 + f64::from(i) * 0.1;
        let kind = if i % 10 == 5 {
            VerdictKind::Moving
        } else {
            VerdictKind::Stuck
        };
        if verdict(&mut c, kind, t).contains(&Action::StopWheels) {
            stopped_at = Some(t);
            break;
        }
    }
    let t = stopped_at.expect("the wheels stopped");
    assert!((t - 14.0).abs() < 1e-9, "stopped at {t}");
}

#[test]
fn the_give_up_also_waits_for_confirmation() {
    let mut c = ReconfigController::new(
        ReconfigParams {
            max_deployments: 1,
            ..params()
        },
        small_cycle(),
    )
    .unwrap()
    .with_confirm_stuck_s(1.0)
    .unwrap();
    c.start(0.0).unwrap();
    assert!(verdict(&mut c, VerdictKind::Stuck, 5.0).is_empty());
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 6.0),
        [Action::StopWheels]
    );
    let mut t = 6.0;
    while c.mode() != Mode::Driving {
        t += 0.5;
        c.tick(t).unwrap();
    }
    // Back on the wheels; after the settle time a fresh Stuck run must be confirmed again.
    let first = t + 1.0;
    assert!(verdict(&mut c, VerdictKind::Stuck, first).is_empty());
    assert!(verdict(&mut c, VerdictKind::Stuck, first + 0.5).is_empty());
    assert_eq!(c.mode(), Mode::Driving);
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, first + 1.0),
        [Action::StopWheels, Action::GiveUp { deployments: 1 }]
    );
    assert_eq!(c.mode(), Mode::GaveUp);
}

#[test]
fn stuck_runs_before_a_deployment_do_not_carry_over() {
    // A run under way when the settle time after a cycle starts is forgotten.
    let mut c = confirming(1.0);
    let back = play_cycle_confirmed(&mut c, 10.0);
    assert_eq!(c.stuck_since(), None);
    assert!(verdict(&mut c, VerdictKind::Stuck, back + 1.0).is_empty());
    assert_eq!(c.stuck_since(), Some(back + 1.0));
}

/// Confirms a Stuck run starting at `t` (1 s) and plays the small cycle; returns when driving
/// resumed.
fn play_cycle_confirmed(c: &mut ReconfigController, t: f64) -> f64 {
    assert!(verdict(c, VerdictKind::Stuck, t).is_empty());
    assert_eq!(
        verdict(c, VerdictKind::Stuck, t + 1.0),
        [Action::StopWheels]
    );
    let mut now = t + 1.0;
    while c.mode() != Mode::Driving {
        now += 0.5;
        c.tick(now).unwrap();
    }
    now
}

#[test]
fn bad_confirmation_times_are_refused() {
    let mut c = confirming(1.0);
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let e = c.set_confirm_stuck_s(bad).unwrap_err();
        assert!(
            matches!(e, Error::Config(ref m) if m.contains("confirm_stuck_s")),
            "{e}"
        );
        assert_eq!(c.confirm_stuck_s(), 1.0, "unchanged after {bad}");
    }
    assert!(
        ReconfigController::new(params(), small_cycle())
            .unwrap()
            .with_confirm_stuck_s(-1.0)
            .is_err()
    );
}

/// Plays the deployment under way (ticking every 0.5 s) until the controller drives again;
/// returns the time driving resumed and the leg cycles played (deploy pose 0 sent).
fn play_out(c: &mut ReconfigController, mut t: f64) -> (f64, usize) {
    let mut cycles = 0;
    while c.mode() != Mode::Driving {
        t += 0.5;
        cycles += c
            .tick(t)
            .unwrap()
            .iter()
            .filter(|a| matches!(a, Action::DeployLegs { pose: 0, .. }))
            .count();
        assert!(t < 10_000.0, "the deployment never ends");
    }
    (t, cycles)
}

/// Deploys on a Stuck verdict at `t` (no confirmation) and plays the deployment out; returns
/// when driving resumed and the cycles played.
fn deploy(c: &mut ReconfigController, t: f64) -> (f64, usize) {
    assert_eq!(verdict(c, VerdictKind::Stuck, t), [Action::StopWheels]);
    play_out(c, t)
}

#[test]
fn escalation_adds_a_cycle_per_failed_deployment_up_to_its_bound() {
    let mut c = ctl(ReconfigParams {
        max_deployments: 8,
        escalation_cycles: 2,
        ..params()
    });
    c.start(0.0).unwrap();
    let mut t = 5.0;
    let mut played = Vec::new();
    for _ in 0..5 {
        let (back, cycles) = deploy(&mut c, t);
        played.push(cycles);
        t = back + 2.0;
    }
    assert_eq!(played, [1, 2, 3, 3, 3]);
    let logged: Vec<(u32, u32)> = c
        .transitions()
        .iter()
        .filter_map(|tr| match tr.cause {
            Cause::Stuck {
                deployment, cycles, ..
            } => Some((deployment, cycles)),
            _ => None,
        })
        .collect();
    assert_eq!(logged, [(1, 1), (2, 2), (3, 3), (4, 3), (5, 3)]);
    // Each cycle of a deployment stops the wheels before its poses (9 s a cycle here).
    // A Moving verdict (mobility regained) starts the escalation again.
    assert!(verdict(&mut c, VerdictKind::Moving, t).is_empty());
    assert_eq!(c.failed_deployments(), 0);
    let (_, cycles) = deploy(&mut c, t + 1.0);
    assert_eq!(cycles, 1);
}

#[test]
fn escalation_starts_from_the_cycles_per_deployment() {
    let mut c = ctl(ReconfigParams {
        max_deployments: 8,
        leg_cycles_per_deployment: 2,
        escalation_cycles: 1,
        ..params()
    });
    c.start(0.0).unwrap();
    let (back, first) = deploy(&mut c, 5.0);
    let (back, second) = deploy(&mut c, back + 2.0);
    let (_, third) = deploy(&mut c, back + 2.0);
    assert_eq!([first, second, third], [2, 3, 3]);
}

#[test]
fn without_escalation_every_deployment_plays_the_same_cycles() {
    // The thesis's preset (and the default): failed deployments change nothing.
    for cycles_per in [1, 2] {
        let mut c = ctl(ReconfigParams {
            max_deployments: 8,
            leg_cycles_per_deployment: cycles_per,
            ..params()
        });
        c.start(0.0).unwrap();
        let mut t = 5.0;
        for _ in 0..4 {
            let (back, cycles) = deploy(&mut c, t);
            assert_eq!(cycles, cycles_per as usize);
            t = back + 2.0;
        }
        assert_eq!(c.failed_deployments(), 4);
    }
}

/// A controller with a 4 s confirmation and the re-stall rule (`window`, `confirm`), that has
/// played one deployment (confirmed from 10 s to 14 s): returns it and the time driving
/// resumed (23 s: 2 s stop settle and the 7 s cycle; verdicts count from 24 s).
fn after_one_deployment(window: f64, confirm: f64) -> (ReconfigController, f64) {
    let mut c = ReconfigController::new(
        ReconfigParams {
            max_deployments: 8,
            restall_window_s: window,
            restall_confirm_s: confirm,
            ..params()
        },
        small_cycle(),
    )
    .unwrap()
    .with_confirm_stuck_s(4.0)
    .unwrap();
    c.start(0.0).unwrap();
    assert!(verdict(&mut c, VerdictKind::Stuck, 10.0).is_empty());
    assert!(verdict(&mut c, VerdictKind::Stuck, 13.9).is_empty());
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, 14.0),
        [Action::StopWheels]
    );
    let (back, _) = play_out(&mut c, 14.0);
    assert_eq!(back, 23.0);
    (c, back)
}

/// Feeds Stuck verdicts every 0.1 s from `from`; returns the frame time of the one that
/// stopped the wheels (within 10 s), if any.
fn stuck_until_stop(c: &mut ReconfigController, from: f64) -> Option<f64> {
    (0..100).map(|i| from + f64::from(i) * 0.1).find(|&t| {
        let a = verdict(c, VerdictKind::Stuck, t);
        assert!(a.iter().all(|a| !a.is_leg_action()));
        a.contains(&Action::StopWheels)
    })
}

fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() < 1e-9)
}

#[test]
fn a_restall_within_the_window_confirms_at_once() {
    // The detector has no reference for a while after its reset: Unknown, then Stuck 5 s after
    // the retraction, within the 8 s window.
    let (mut c, back) = after_one_deployment(8.0, 0.0);
    for i in 0..40 {
        assert!(
            verdict(
                &mut c,
                VerdictKind::Unknown,
                back + 1.0 + f64::from(i) * 0.1
            )
            .is_empty()
        );
    }
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, back + 5.0),
        [Action::StopWheels]
    );
    assert_eq!(c.failed_deployments(), 2);
    assert!(matches!(
        c.transitions().last().unwrap().cause,
        Cause::Stuck { deployment: 2, .. }
    ));
}

#[test]
fn a_restall_with_a_short_confirmation_waits_for_it() {
    let (mut c, back) = after_one_deployment(8.0, 1.0);
    let stopped = stuck_until_stop(&mut c, back + 5.0);
    assert!(close(stopped, back + 6.0), "{stopped:?}");
    // The shorter of the two applies: a re-stall confirmation above the ordinary one is cut.
    let (mut c, back) = after_one_deployment(8.0, 10.0);
    let stopped = stuck_until_stop(&mut c, back + 5.0);
    assert!(close(stopped, back + 9.0), "{stopped:?}");
}

#[test]
fn a_stall_outside_the_window_or_after_moving_needs_the_whole_confirmation() {
    // The run begins 9 s after the retraction: outside the 8 s window.
    let (mut c, back) = after_one_deployment(8.0, 0.0);
    let stopped = stuck_until_stop(&mut c, back + 9.0);
    assert!(close(stopped, back + 13.0), "{stopped:?}");
    // The run began 8 s after, within the window: it keeps the short confirmation as it goes on.
    let (mut c, back) = after_one_deployment(8.0, 1.0);
    let stopped = stuck_until_stop(&mut c, back + 8.0);
    assert!(close(stopped, back + 9.0), "{stopped:?}");
    // A Moving verdict in between: the terrain is not known to be bad any more.
    let (mut c, back) = after_one_deployment(8.0, 0.0);
    assert!(verdict(&mut c, VerdictKind::Moving, back + 5.0).is_empty());
    assert_eq!(c.failed_deployments(), 0);
    let stopped = stuck_until_stop(&mut c, back + 5.5);
    assert!(close(stopped, back + 9.5), "{stopped:?}");
    // A window of 0 turns the rule off (the thesis; the default of `ReconfigParams` is below).
    let (mut c, back) = after_one_deployment(0.0, 0.0);
    let stopped = stuck_until_stop(&mut c, back + 5.0);
    assert!(close(stopped, back + 9.0), "{stopped:?}");
}

#[test]
fn a_broken_restall_run_needs_the_whole_confirmation_once_the_window_is_over() {
    // Confirmation 2 s for re-stalls (gap allowance 0.2 s): a run from 5 s to 6 s is broken by
    // 0.5 s of Unknown; the next one begins 6.5 s after the retraction (still in the 7 s
    // window, 2 s) and then one at 7.5 s (outside: 4 s).
    let (mut c, back) = after_one_deployment(7.0, 2.0);
    assert!(stuck_until_stop_for(&mut c, back + 5.0, 10).is_none());
    assert!(verdict(&mut c, VerdictKind::Unknown, back + 6.5).is_empty());
    assert_eq!(c.stuck_since(), None);
    assert!(stuck_until_stop_for(&mut c, back + 6.6, 5).is_none());
    assert!(verdict(&mut c, VerdictKind::Unknown, back + 7.4).is_empty());
    assert_eq!(c.stuck_since(), None);
    let stopped = stuck_until_stop(&mut c, back + 7.5);
    assert!(close(stopped, back + 11.5), "{stopped:?}");
}

/// Like [`stuck_until_stop`], but only `n` verdicts.
fn stuck_until_stop_for(c: &mut ReconfigController, from: f64, n: i32) -> Option<f64> {
    (0..n)
        .map(|i| from + f64::from(i) * 0.1)
        .find(|&t| verdict(c, VerdictKind::Stuck, t).contains(&Action::StopWheels))
}

#[test]
fn the_restall_rule_never_shortens_the_first_stall_or_the_give_up_count() {
    // No retraction yet: the first stall needs the whole confirmation.
    let mut c = ReconfigController::new(
        ReconfigParams {
            max_deployments: 1,
            restall_window_s: 100.0,
            restall_confirm_s: 0.0,
            ..params()
        },
        small_cycle(),
    )
    .unwrap()
    .with_confirm_stuck_s(4.0)
    .unwrap();
    c.start(0.0).unwrap();
    let stopped = stuck_until_stop(&mut c, 3.0);
    assert!(close(stopped, 7.0), "{stopped:?}");
    let (back, _) = play_out(&mut c, 7.0);
    // The re-stall gives up at once (max_deployments = 1): the count is not changed.
    assert_eq!(
        verdict(&mut c, VerdictKind::Stuck, back + 5.0),
        [Action::StopWheels, Action::GiveUp { deployments: 1 }]
    );
    // After a restart the rule is off until a retraction.
    c.start(back + 6.0).unwrap();
    let stopped = stuck_until_stop(&mut c, back + 9.0);
    assert!(close(stopped, back + 13.0), "{stopped:?}");
}

#[test]
fn the_rover_configuration_sets_and_checks_the_new_keys() {
    use rover_hal::config::RoverConfig;
    let example = include_str!("../examples/rover.toml");
    assert_eq!(
        RoverConfig::from_toml(example).unwrap().controller,
        ReconfigParams::default()
    );
    let with = |from: &str, to: &str| {
        assert!(example.contains(from), "{from}");
        RoverConfig::from_toml(&example.replacen(from, to, 1))
    };
    let c = with("escalation_cycles = 0", "escalation_cycles = 2")
        .unwrap()
        .controller;
    assert_eq!(c.escalation_cycles, 2);
    let c = with("restall_window_s = 8.0", "restall_window_s = 0.0")
        .unwrap()
        .controller;
    assert_eq!(c.restall_window_s, 0.0);
    let c = with("mobility_confirm_s = 2.0", "mobility_confirm_s = 0.0")
        .unwrap()
        .controller;
    assert_eq!(c.mobility_confirm_s, 0.0);
    // Left out, it is the default.
    let c = with("mobility_confirm_s = 2.0", "").unwrap().controller;
    assert_eq!(
        c.mobility_confirm_s,
        rover_hal::reconfig::DEFAULT_MOBILITY_CONFIRM_S
    );
    for (from, to, field) in [
        (
            "restall_window_s = 8.0",
            "restall_window_s = -1.0",
            "controller.restall_window_s",
        ),
        (
            "restall_confirm_s = 2.0",
            "restall_confirm_s = nan",
            "controller.restall_confirm_s",
        ),
        (
            "escalation_cycles = 0",
            "escalation_cycles = 4294967295",
            "escalation_cycles",
        ),
        (
            "mobility_confirm_s = 2.0",
            "mobility_confirm_s = -2.0",
            "controller.mobility_confirm_s",
        ),
        (
            "mobility_confirm_s = 2.0",
            "mobility_confirm_s = inf",
            "controller.mobility_confirm_s",
        ),
    ] {
        let e = with(from, to).unwrap_err();
        assert!(matches!(e, Error::Config(_)), "{e:?}");
        assert!(e.to_string().contains(field), "{e}");
    }
}

#[test]
fn the_defaults_and_the_thesis_preset() {
    let d = ReconfigParams::default();
    assert_eq!(d.escalation_cycles, 0);
    assert_eq!(
        d.restall_window_s,
        rover_hal::reconfig::DEFAULT_RESTALL_WINDOW_S
    );
    assert_eq!(
        d.restall_confirm_s,
        rover_hal::reconfig::DEFAULT_RESTALL_CONFIRM_S
    );
    assert_eq!((d.restall_window_s, d.restall_confirm_s), (8.0, 2.0));
    assert_eq!(
        d.mobility_confirm_s,
        rover_hal::reconfig::DEFAULT_MOBILITY_CONFIRM_S
    );
    assert_eq!(d.mobility_confirm_s, 2.0);
    assert_eq!(ReconfigParams::thesis().mobility_confirm_s, 0.0);
    // The thesis: the first Stuck verdict deploys, every time, for one cycle.
    let mut c = ReconfigController::new(ReconfigParams::thesis(), small_cycle()).unwrap();
    assert_eq!(c.confirm_stuck_s(), 0.0);
    c.start(0.0).unwrap();
    let mut t = 5.0;
    for n in 1..=3 {
        let (back, cycles) = deploy(&mut c, t);
        assert_eq!((c.failed_deployments(), cycles), (n, 1));
        t = back + 2.0;
    }
}

// ---- Regained mobility must be confirmed ---------------------------------------------------

/// Like [`after_one_deployment`] (4 s confirmation, retraction at 23 s), with the re-stall rule
/// of the defaults (8 s window, 2 s) and `mobility` as the confirmation of regained mobility.
fn deployed_once(mobility: f64) -> (ReconfigController, f64) {
    let mut c = ReconfigController::new(
        ReconfigParams {
            max_deployments: 8,
            restall_window_s: 8.0,
            restall_confirm_s: 2.0,
            mobility_confirm_s: mobility,
            ..params()
        },
        small_cycle(),
    )
    .unwrap()
    .with_confirm_stuck_s(4.0)
    .unwrap();
    c.start(0.0).unwrap();
    let stopped = stuck_until_stop(&mut c, 10.0);
    assert!(close(stopped, 14.0), "{stopped:?}");
    let (back, _) = play_out(&mut c, 14.0);
    assert_eq!((back, c.failed_deployments()), (23.0, 1));
    (c, back)
}

/// Verdicts every 0.1 s from `from` (10 fps): `kind_at(i)` for the `i`-th; returns the frame
/// time of the one that stopped the wheels, if any did within `n` frames.
fn feed(
    c: &mut ReconfigController,
    from: f64,
    n: i32,
    kind_at: impl Fn(i32) -> VerdictKind,
) -> Option<f64> {
    (0..n)
        .map(|i| (i, from + f64::from(i) * 0.1))
        .find_map(|(i, t)| {
            let a = verdict(c, kind_at(i), t);
            assert!(a.iter().all(|a| !a.is_leg_action()));
            a.contains(&Action::StopWheels).then_some(t)
        })
}

fn regained(c: &ReconfigController) -> usize {
    c.transitions()
        .iter()
        .filter(|t| matches!(t.cause, Cause::MobilityRegained { .. }))
        .count()
}

#[test]
fn one_moving_frame_in_a_restall_keeps_the_restall_rule_and_the_count() {
    // After the retraction, Unknown until the detector has a reference again (5 s), then Stuck
    // with one Moving frame 0.5 s into the run (noise while the rover rocks in the dune).
    let flicker = |i| {
        if i == 5 {
            VerdictKind::Moving
        } else {
            VerdictKind::Stuck
        }
    };
    let (mut c, back) = deployed_once(1.0);
    assert_eq!(feed(&mut c, back + 1.0, 40, |_| VerdictKind::Unknown), None);
    let stopped = feed(&mut c, back + 5.0, 100, flicker);
    // A re-stall: 2 s, and the second failed deployment in a row.
    assert!(close(stopped, back + 7.0), "{stopped:?}");
    assert_eq!((c.failed_deployments(), regained(&c)), (2, 0));
    assert!(matches!(
        c.transitions().last().unwrap().cause,
        Cause::Stuck { deployment: 2, .. }
    ));
    // With 0 (the behaviour before), the one frame counted as regained mobility: the count was
    // reset and the re-stall took the whole 4 s.
    let (mut c, back) = deployed_once(0.0);
    feed(&mut c, back + 1.0, 40, |_| VerdictKind::Unknown);
    let stopped = feed(&mut c, back + 5.0, 100, flicker);
    assert!(close(stopped, back + 9.0), "{stopped:?}");
    assert_eq!((c.failed_deployments(), regained(&c)), (1, 1));
}

#[test]
fn one_moving_frame_before_a_restall_does_not_turn_the_rule_off() {
    // The detector's first judged verdict after the reset is Moving, the rest Stuck.
    for (mobility, stop_after, failed) in [(1.0, 2.0, 2), (0.0, 4.0, 1)] {
        let (mut c, back) = deployed_once(mobility);
        assert!(verdict(&mut c, VerdictKind::Moving, back + 4.9).is_empty());
        let stopped = stuck_until_stop(&mut c, back + 5.0);
        assert!(
            close(stopped, back + 5.0 + stop_after),
            "{mobility}: {stopped:?}"
        );
        assert_eq!(c.failed_deployments(), failed, "{mobility}");
    }
}

#[test]
fn held_moving_verdicts_regain_mobility_after_the_confirmation_time() {
    let (mut c, back) = deployed_once(1.0);
    // Moving from 5 s after the retraction, at 10 fps: still a failed deployment until the
    // run has held 1 s.
    for i in 0..10 {
        let t = back + 5.0 + f64::from(i) * 0.1;
        assert!(verdict(&mut c, VerdictKind::Moving, t).is_empty());
        assert_eq!(c.failed_deployments(), 1, "at {t}");
        assert_eq!(c.moving_since(), Some(back + 5.0));
    }
    assert!(verdict(&mut c, VerdictKind::Moving, back + 6.0).is_empty());
    assert_eq!(c.failed_deployments(), 0);
    let last = *c.transitions().last().unwrap();
    assert_eq!((last.from, last.to), (Mode::Driving, Mode::Driving));
    assert_eq!(
        last.cause,
        Cause::MobilityRegained {
            verdict_time: back + 6.0,
            after: 1
        }
    );
    // More Moving verdicts log nothing more.
    assert!(verdict(&mut c, VerdictKind::Moving, back + 6.1).is_empty());
    assert_eq!(regained(&c), 1);
    // The re-stall rule is off: a stall 7 s after the retraction takes the whole 4 s.
    let stopped = stuck_until_stop(&mut c, back + 7.0);
    assert!(close(stopped, back + 11.0), "{stopped:?}");
    assert_eq!(c.failed_deployments(), 1);
}

#[test]
fn stuck_or_unknown_verdicts_break_a_moving_run() {
    for breaker in [VerdictKind::Stuck, VerdictKind::Unknown] {
        let (mut c, back) = deployed_once(1.0);
        // 0.9 s of Moving, one breaker, then Moving again from 6.5 s: nothing before the
        // second run has held 1 s.
        let moving = |_| VerdictKind::Moving;
        assert_eq!(feed(&mut c, back + 5.0, 10, moving), None);
        assert_eq!(c.moving_since(), Some(back + 5.0));
        assert!(verdict(&mut c, breaker, back + 6.0).is_empty());
        assert_eq!(c.moving_since(), None, "{breaker:?}");
        assert_eq!(feed(&mut c, back + 6.5, 10, moving), None);
        assert_eq!(c.failed_deployments(), 1, "{breaker:?}");
        assert_eq!(c.moving_since(), Some(back + 6.5), "{breaker:?}");
        assert_eq!(regained(&c), 0);
        assert!(verdict(&mut c, VerdictKind::Moving, back + 7.5).is_empty());
        assert_eq!(c.failed_deployments(), 0, "{breaker:?}");
        assert_eq!(
            c.transitions().last().unwrap().cause,
            Cause::MobilityRegained {
                verdict_time: back + 7.5,
                after: 1
            }
        );
    }
}

#[test]
fn a_moving_run_does_not_survive_a_restart() {
    let (mut c, back) = deployed_once(1.0);
    assert!(verdict(&mut c, VerdictKind::Moving, back + 5.0).is_empty());
    assert_eq!(c.moving_since(), Some(back + 5.0));
    c.halt(back + 5.5).unwrap();
    assert_eq!(c.moving_since(), Some(back + 5.0), "halted: nothing judged");
    c.start(back + 5.5).unwrap();
    assert_eq!((c.moving_since(), c.failed_deployments()), (None, 0));
}

/// A rover trapped for good that rocks: after each retraction the detector says Unknown for
/// 5 s (no reference), then Stuck at 10 fps with one Moving frame every second. Returns the
/// controller's state after at most `until` seconds.
fn rocking_in_a_trap(mobility: f64, until: f64) -> ReconfigController {
    let gait = BuiltinGait::FourLeg.load().unwrap();
    let mut c = ReconfigController::new(
        ReconfigParams {
            mobility_confirm_s: mobility,
            ..ReconfigParams::default()
        },
        gait.leg_cycle(),
    )
    .unwrap();
    c.start(0.0).unwrap();
    let mut reset_at = 0.0;
    let mut t = 0.0;
    while t < until && c.mode() != Mode::GaveUp {
        t = ((t + 0.1) * 10.0).round() / 10.0;
        let mut actions = c.tick(t).unwrap();
        if c.mode() == Mode::Driving {
            let frame = ((t - reset_at) * 10.0).round() as i64;
            let kind = if t - reset_at < 5.0 {
                VerdictKind::Unknown
            } else if frame % 10 == 7 {
                VerdictKind::Moving
            } else {
                VerdictKind::Stuck
            };
            actions.extend(verdict(&mut c, kind, t));
        }
        if actions.contains(&Action::ResetDetector) {
            reset_at = t;
        }
    }
    c
}

#[test]
fn a_rover_rocking_in_a_trap_gives_up() {
    let c = rocking_in_a_trap(ReconfigParams::default().mobility_confirm_s, 3000.0);
    assert_eq!(c.mode(), Mode::GaveUp);
    assert_eq!(c.total_deployments(), 8);
    assert_eq!(regained(&c), 0);
    // Every deployment after the first was a re-stall, confirmed in 2 s.
    let confirmed: Vec<f64> = c
        .transitions()
        .windows(2)
        .filter_map(|w| match (w[0].cause, w[1].cause) {
            (Cause::LegsRetracted, Cause::Stuck { .. } | Cause::ProgressDiscontinued { .. }) => {
                Some(w[1].time - w[0].time)
            }
            _ => None,
        })
        .collect();
    assert_eq!(confirmed.len(), 8);
    assert!(
        confirmed.iter().all(|s| (s - 7.0).abs() < 1e-6),
        "{confirmed:?}"
    );
    // With the first Moving verdict counting (0, the behaviour before), the flickers reset the
    // count after every deployment: still deploying after 3000 s, never giving up.
    let c = rocking_in_a_trap(0.0, 3000.0);
    assert_ne!(c.mode(), Mode::GaveUp);
    assert!(regained(&c) > 40, "{}", regained(&c));
    assert!(c.total_deployments() > 40, "{}", c.total_deployments());
    assert!(c.failed_deployments() <= 1);
}
