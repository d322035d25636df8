//! Property tests of the reconfiguration controller: arbitrary inputs never panic, the legs
//! never move unless a confirmed run of Stuck verdicts started a deployment, and only a
//! confirmed run of Moving verdicts counts as regained mobility.

use std::time::Duration;

use proptest::prelude::*;
use rover_hal::gait::{BuiltinGait, CyclePose, LegCycle, Phase};
use rover_hal::reconfig::{Action, Cause, Mode, ReconfigController, ReconfigParams};
use terrain_core::motion::{Verdict, VerdictKind};

#[derive(Debug, Clone)]
enum Op {
    Verdict(VerdictKind, f64),
    Tick(f64),
    Progress(f64, usize),
    Start(f64),
    Halt(f64),
}

fn time() -> impl Strategy<Value = f64> {
    prop_oneof![
        20 => 0.0..200.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => -10.0..0.0f64,
    ]
}

fn kind() -> impl Strategy<Value = VerdictKind> {
    prop_oneof![
        Just(VerdictKind::Moving),
        Just(VerdictKind::Stuck),
        Just(VerdictKind::Unknown)
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        8 => (kind(), time()).prop_map(|(k, t)| Op::Verdict(k, t)),
        8 => time().prop_map(Op::Tick),
        3 => (time(), 0usize..6).prop_map(|(t, p)| Op::Progress(t, p)),
        1 => time().prop_map(Op::Start),
        1 => time().prop_map(Op::Halt),
    ]
}

fn params() -> impl Strategy<Value = ReconfigParams> {
    (
        0.0..3.0f64,
        0.0..3.0f64,
        1u32..5,
        1u32..4,
        prop_oneof![Just(0.0), 0.1..2.0f64],
    )
        .prop_map(|(stop, settle, max, cycles, refresh)| ReconfigParams {
            drive_speed: 0.5,
            stop_settle_s: stop,
            settle_s: settle,
            max_deployments: max,
            leg_cycles_per_deployment: cycles,
            drive_refresh_s: refresh,
            confirm_stuck_s: 0.0,
            ..ReconfigParams::default()
        })
}

fn cycle() -> impl Strategy<Value = LegCycle> {
    (0usize..3, 1usize..4, 0usize..3, 0u64..3000).prop_map(|(d, s, r, ms)| {
        let mut poses = Vec::new();
        for (n, phase) in [(d, Phase::Deploy), (s, Phase::Step), (r, Phase::Retract)] {
            for _ in 0..n {
                poses.push(CyclePose {
                    pose: poses.len(),
                    phase,
                    duration: Duration::from_millis(ms + 100 * poses.len() as u64),
                });
            }
        }
        LegCycle::new(poses).unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn arbitrary_inputs_keep_the_invariants(
        params in params(),
        cycle in cycle(),
        start in 0.0..5.0f64,
        confirm in prop_oneof![Just(0.0), 0.0..3.0f64],
        ops in prop::collection::vec(op(), 0..120),
    ) {
        let mut c = ReconfigController::new(params, cycle)
            .unwrap()
            .with_confirm_stuck_s(confirm)
            .unwrap();
        c.start(start).unwrap();
        // Whether the legs are out: from the first leg action to the ResetDetector that ends the
        // cycle (or a halt).
        let mut legs_out = false;
        for op in ops {
            let before = c.mode();
            let log_len = c.transitions().len();
            let result = match op {
                Op::Verdict(k, t) => c.on_verdict(&Verdict::new(k, t)),
                Op::Tick(t) => c.tick(t),
                Op::Progress(t, p) => c.on_gait_progress(t, p),
                Op::Start(t) => c.start(t),
                Op::Halt(t) => c.halt(t),
            };
            let t = match op {
                Op::Verdict(_, t) | Op::Tick(t) | Op::Progress(t, _) | Op::Start(t) | Op::Halt(t) => t,
            };
            let actions = match result {
                Ok(a) => { prop_assert!(t.is_finite()); a }
                Err(_) => {
                    prop_assert!(!t.is_finite());
                    prop_assert_eq!(c.mode(), before);
                    prop_assert_eq!(c.transitions().len(), log_len);
                    continue;
                }
            };
            let new = &c.transitions()[log_len..];
            // A leg action while driving only after a Stuck verdict in this very call.
            if before == Mode::Driving && actions.iter().any(Action::is_leg_action) {
                let stuck = new.iter().any(|tr| tr.from == Mode::Driving
                    && matches!(tr.cause, Cause::Stuck { .. }));
                prop_assert!(stuck, "legs moved from Driving without Stuck: {:?}", new);
                prop_assert!(matches!(op, Op::Verdict(VerdictKind::Stuck, _)));
            }
            // Only a Stuck verdict starts a deployment; Unknown and Moving never do.
            for tr in new {
                if tr.from == Mode::Driving && tr.to == Mode::StoppingWheels {
                    prop_assert!(matches!(op, Op::Verdict(VerdictKind::Stuck, _)), "{:?}", op);
                }
            }
            // At most one pose per call.
            prop_assert!(actions.iter().filter(|a| a.is_leg_action()).count() <= 1);
            for a in &actions {
                match a {
                    Action::Drive { .. } => prop_assert!(!legs_out, "drove with the legs out"),
                    Action::ResetDetector => legs_out = false,
                    a if a.is_leg_action() => {
                        legs_out = true;
                        prop_assert!(c.mode().legs_active());
                    }
                    _ => {}
                }
            }
            if c.mode() == Mode::Halted {
                legs_out = false;
            }
            prop_assert!(c.failed_deployments() <= params.max_deployments);
            prop_assert_eq!(c.current_pose().is_some(), c.mode().legs_active());
            // Consecutive transitions chain.
            for w in c.transitions().windows(2) {
                prop_assert_eq!(w[0].to, w[1].from);
                prop_assert!(w[0].time <= w[1].time);
            }
        }
    }

    #[test]
    fn a_stuck_verdict_always_ends_back_on_the_wheels_or_giving_up(
        stuck_at in 3.0..50.0f64,
        tick in 0.05..1.5f64,
        builtin in 0usize..3,
    ) {
        let gait = BuiltinGait::ALL[builtin].load().unwrap();
        let mut c = ReconfigController::new(ReconfigParams::default(), gait.leg_cycle())
            .unwrap()
            .with_confirm_stuck_s(0.0)
            .unwrap();
        c.start(0.0).unwrap();
        let a = c.on_verdict(&Verdict::new(VerdictKind::Stuck, stuck_at)).unwrap();
        prop_assert_eq!(a, vec![Action::StopWheels]);
        let mut t = stuck_at;
        let mut poses = Vec::new();
        while c.mode() != Mode::Driving {
            t += tick;
            poses.extend(c.tick(t).unwrap().iter().filter_map(Action::pose).map(|p| p.0));
            prop_assert!(t < stuck_at + 200.0);
        }
        prop_assert_eq!(poses, (0..gait.poses().len()).collect::<Vec<_>>());
        let total = 2.0 + gait.leg_cycle().total_duration().as_secs_f64();
        // Each pose waits for the first tick at or after its end: at most one tick late each.
        prop_assert!(t >= stuck_at + total - 1e-9);
        prop_assert!(t <= stuck_at + total + tick * (gait.poses().len() + 2) as f64 + 1e-9);
    }
}

/// The escalation, re-stall and regained-mobility parameters on top of [`params`].
fn policy_params() -> impl Strategy<Value = ReconfigParams> {
    (
        params(),
        prop_oneof![Just(0u32), 1u32..4],
        prop_oneof![Just(0.0), 0.0..20.0f64],
        prop_oneof![Just(0.0), 0.0..5.0f64],
        prop_oneof![Just(0.0), 0.0..5.0f64],
        prop_oneof![Just(0.0), Just(1.0), 0.0..3.0f64],
    )
        .prop_map(
            |(p, escalation, window, restall, confirm, mobility)| ReconfigParams {
                escalation_cycles: escalation,
                restall_window_s: window,
                restall_confirm_s: restall,
                confirm_stuck_s: confirm,
                mobility_confirm_s: mobility,
                max_deployments: p.max_deployments + 3,
                ..p
            },
        )
}

/// A walk in time: each step an input after a delay, so that deployments play out.
fn walk() -> impl Strategy<Value = Vec<(u8, f64)>> {
    prop::collection::vec(
        (
            prop_oneof![
                40 => Just(0u8), // Stuck verdict
                6 => Just(1u8), // Moving verdict
                6 => Just(2u8), // Unknown verdict
                12 => Just(3u8), // tick
                2 => Just(4u8), // the pose being played is reached
                1 => Just(5u8), // halt and start again
            ],
            prop_oneof![4 => 0.0..0.3f64, 1 => 0.3..5.0f64],
        ),
        0..600,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// With escalation, the re-stall rule and the confirmation of regained mobility: leg
    /// actions are the gait's poses (kind, index and duration), the wheels are stopped
    /// whenever a leg pose goes out, a deployment starts only on a Stuck verdict that ends a
    /// run held for the confirmation time (or, for a re-stall within the window with no
    /// regained mobility since, the re-stall's), each deployment plays the cycles its
    /// escalation allows, and the count of failed deployments only falls when Moving verdicts
    /// alone have held for `mobility_confirm_s` (or on a restart).
    #[test]
    fn escalation_and_restalls_keep_the_legs_safe(
        params in policy_params(),
        builtin in 0usize..3,
        walk in walk(),
    ) {
        let gait = BuiltinGait::ALL[builtin].load().unwrap();
        let mut c = ReconfigController::new(params, gait.leg_cycle()).unwrap();
        let mut t = 0.0;
        c.start(t).unwrap();
        let mut wheels_on = true;
        let mut legs_out = false;
        // Cycles the current deployment plays, and the last cycle started.
        let mut cycles = 0u32;
        let mut cycle = 0u32;
        // When the legs last retracted, while no Moving verdict regained mobility since.
        let mut retracted: Option<f64> = None;
        // The first Moving verdict since the last other verdict or detector reset, judged or
        // not: never later than the start of the controller's own run of Moving verdicts.
        let mut moving_from: Option<f64> = None;
        for (what, dt) in walk {
            t += dt;
            let run_start = c.stuck_since();
            let failed_before = c.failed_deployments();
            let log_len = c.transitions().len();
            let actions = match what {
                0 => c.on_verdict(&Verdict::new(VerdictKind::Stuck, t)),
                1 => c.on_verdict(&Verdict::new(VerdictKind::Moving, t)),
                2 => c.on_verdict(&Verdict::new(VerdictKind::Unknown, t)),
                3 => c.tick(t),
                4 => match c.current_pose() {
                    Some(p) => c.on_gait_progress(t, p),
                    None => c.tick(t),
                },
                _ => {
                    let mut a = c.halt(t).unwrap();
                    a.extend(c.start(t).unwrap());
                    Ok(a)
                }
            }
            .unwrap();
            match what {
                1 => {
                    moving_from.get_or_insert(t);
                }
                0 | 2 => moving_from = None,
                _ => {}
            }
            let mut restarted = false;
            for tr in &c.transitions()[log_len..] {
                match tr.cause {
                    Cause::Stuck { verdict_time, deployment, cycles: n } => {
                        let extra = (deployment - 1).min(params.escalation_cycles);
                        prop_assert_eq!(n, params.leg_cycles_per_deployment + extra);
                        prop_assert!(deployment == 1 || params.escalation_cycles > 0
                            || n == params.leg_cycles_per_deployment);
                        cycles = n;
                        cycle = 1;
                        prop_assert_eq!(what, 0, "a deployment on another input");
                        prop_assert_eq!(verdict_time, t);
                        let since = run_start.unwrap_or(verdict_time);
                        let held = verdict_time - since;
                        let shortest = params.confirm_stuck_s.min(params.restall_confirm_s);
                        prop_assert!(held >= shortest - 1e-9, "deployed after {} s", held);
                        if held < params.confirm_stuck_s - 1e-9 {
                            let r = retracted.expect("a short confirmation without a retraction");
                            prop_assert!(deployment > 1);
                            prop_assert!(params.restall_window_s > 0.0);
                            prop_assert!(since - r <= params.restall_window_s + 1e-9);
                            prop_assert!(held >= params.restall_confirm_s - 1e-9);
                        }
                    }
                    Cause::ProgressDiscontinued { verdict_time, deployments } => {
                        prop_assert_eq!(what, 0, "gave up on another input");
                        prop_assert_eq!(verdict_time, t);
                        prop_assert_eq!(deployments, params.max_deployments);
                        let held = verdict_time - run_start.unwrap_or(verdict_time);
                        let shortest = params.confirm_stuck_s.min(params.restall_confirm_s);
                        prop_assert!(held >= shortest - 1e-9, "gave up after {} s", held);
                    }
                    Cause::NextLegCycle { cycle: k } => {
                        prop_assert_eq!(k, cycle + 1);
                        prop_assert!(k <= cycles, "cycle {} of {}", k, cycles);
                        cycle = k;
                    }
                    Cause::LegsRetracted => {
                        prop_assert_eq!(cycle, cycles, "retracted after {} of {}", cycle, cycles);
                        retracted = Some(tr.time);
                    }
                    Cause::MobilityRegained { verdict_time, after } => {
                        prop_assert_eq!(what, 1, "mobility regained on another input");
                        prop_assert_eq!(verdict_time, t);
                        prop_assert_eq!(after, failed_before);
                        prop_assert!(after > 0);
                        let held = moving_from.map(|m| t - m);
                        prop_assert!(
                            held.is_some_and(|h| h >= params.mobility_confirm_s),
                            "regained after {:?} s of Moving, {} needed", held,
                            params.mobility_confirm_s
                        );
                        retracted = None;
                    }
                    Cause::Started => {
                        retracted = None;
                        restarted = true;
                    }
                    Cause::Halted => {
                        legs_out = false;
                        retracted = None;
                    }
                    _ => {}
                }
            }
            for a in &actions {
                match *a {
                    Action::Drive { .. } => {
                        prop_assert!(!legs_out, "drove with the legs out");
                        wheels_on = true;
                    }
                    Action::StopWheels | Action::GiveUp { .. } => wheels_on = false,
                    Action::ResetDetector => {
                        legs_out = false;
                        moving_from = None;
                    }
                    Action::DeployLegs { pose, duration }
                    | Action::GaitStep { pose, duration }
                    | Action::RetractLegs { pose, duration } => {
                        prop_assert!(!wheels_on, "a leg pose with the wheels driving");
                        legs_out = true;
                        let gp = gait.poses().get(pose);
                        prop_assert!(gp.is_some(), "pose {} of {}", pose, gait.poses().len());
                        let gp = gp.unwrap();
                        prop_assert_eq!(duration, gp.duration);
                        let phase = match a {
                            Action::DeployLegs { .. } => Phase::Deploy,
                            Action::GaitStep { .. } => Phase::Step,
                            _ => Phase::Retract,
                        };
                        prop_assert_eq!(phase, gp.phase);
                    }
                }
            }
            prop_assert!(c.failed_deployments() <= params.max_deployments);
            // The count falls only when mobility is regained (or on a restart).
            let regained = c.transitions()[log_len..]
                .iter()
                .any(|tr| matches!(tr.cause, Cause::MobilityRegained { .. }));
            if c.failed_deployments() < failed_before {
                prop_assert!(regained || restarted, "count fell from {}", failed_before);
            }
        }
    }
}
