//! Glowstick light (5 %) on the twin: `DenoiseParams::low_light()` against the single-frame
//! denoising rule (`DenoiseParams::default()`), both through the whole closed loop.
//!
//! At 5 % the sensor noise (about 6.7 grey levels on a ground mean near 30) leaves noise
//! regions in the landmark mask even after the 3x3 box, which find no partner in the reference
//! frame, so a stalled rover's verdicts keep flickering to Moving and the controller never
//! holds Stuck for its 4 s. Averaged over 8 frames the stalled view keeps its rocks and loses
//! the noise regions: the stall at the obstacle is confirmed. And on a bare floor, where the
//! only "horizon" is where the rover's own light fades (it moves with the rover), the
//! single-frame rule reads Stuck while driving and deploys the legs now and then; requiring
//! landmarks on those frames deploys none.

use rover_hal::gait::BuiltinGait;
use rover_sim::closed_loop::{ClosedLoop, SimConfig, SimGait};
use rover_sim::course::{Course, ZoneKind};
use rover_sim::metrics::Metrics;
use rover_sim::render::Lighting;
use terrain_core::denoise::DenoiseParams;

/// A four-leg trial of the experiment at 5 % light with `denoise`.
fn trial(course: Course, seed: u64, denoise: DenoiseParams) -> Metrics {
    let mut c = SimConfig::new(course);
    c.gait = SimGait::Builtin(BuiltinGait::FourLeg);
    c.lighting = Lighting::glowstick();
    c.seed = seed;
    c.duration_s = 180.0;
    c.vision.denoise = denoise;
    let run = ClosedLoop::new(c).unwrap().run().unwrap();
    println!("{denoise:?}: {:?}", run.metrics);
    run.metrics
}

#[test]
fn a_stall_at_the_obstacle_in_glowstick_light_is_confirmed() {
    let course = || Course::builtin("tile-obstacle").unwrap();
    // Stalled at the obstacle for the rest of the run: a Stuck verdict now and then, never
    // held long enough to deploy the legs.
    let before = trial(course(), 1, DenoiseParams::default());
    assert!(before.truly_stuck_s > 150.0, "{before:?}");
    assert_eq!(before.deployments, 0, "{before:?}");
    assert!(!before.continued_progress, "{before:?}");

    let after = trial(course(), 1, DenoiseParams::low_light());
    assert!(after.legs_deployed && after.deployments >= 1, "{after:?}");
    assert_eq!(after.false_deployments, 0, "{after:?}");
    assert_eq!(after.missed_stuck, 0, "{after:?}");
    assert!(after.continued_progress, "{after:?}");
    let latency = after.detection_latency_max_s.expect("the stalls were seen");
    assert!(latency < 8.0, "{after:?}");
}

#[test]
fn no_legs_deploy_on_a_bare_floor_in_glowstick_light() {
    let floor = || Course::uniform("plain-solid", ZoneKind::Solid, 25.0).unwrap();
    let before = trial(floor(), 2, DenoiseParams::default());
    assert!(before.false_deployments >= 1, "{before:?}");

    let after = trial(floor(), 2, DenoiseParams::low_light());
    assert_eq!(after.deployments, 0, "{after:?}");
    assert_eq!(after.false_stuck_verdicts, 0, "{after:?}");
    assert!(after.continued_progress, "{after:?}");
}
