//! Denoising before the landmark threshold, measured on the twin at 5 %, 50 % and 100 % light.
//!
//! Per course, light and seed the rover drives on its wheels (duty 0.5, the controller's
//! default) until it stalls at the course's barrier (or sinks in the sand) and stays stalled:
//! the camera keeps rendering the frozen view with fresh sensor noise every frame. The plain
//! floors (`plain-tile`, `plain-solid`: 25 m, no barrier) are drives on which "stuck" is always
//! false. Then the rover is frozen at a few poses of the drive (12 s each, fresh sensor noise
//! every frame). Every frame goes through every variant: the raw frame, and each filter of
//! `terrain_core::denoise` fed to the landmark test only (`lm`: signature and horizon from the
//! raw frame), to the horizon and landmark tests (`tests`: the raw frame's signature), or to
//! every stage (`all`), always or when `DenoiseParams::filter_for` says the frame is noisy
//! (`if s/A>=...`: the ground window's `s_g / A_g`, and its measured sensor noise / `A_g`).
//! The default rule is also run with its filtered frames averaged over `K` frames
//! (`avg K`: `DenoiseParams::temporal_frames`, a `FrameAverage` of the filtered frames and of
//! their signatures) and with landmarks required on filtered frames (`needs landmarks`:
//! `DenoiseParams::require_landmarks`, a Stuck verdict without landmarks becomes Unknown).
//! Per light and variant:
//!
//! - `landmarks`: landmark regions of at least `min_landmark_area` pixels per frame (median);
//! - `jitter`: while stalled, the median (and 90th percentile) over frames of the detector's
//!   median motion of the matched landmarks against the frame `tau` earlier, pixels;
//! - `stalled S/M/U`: the verdicts on stalled frames once the stall is `tau` + 0.2 s old;
//! - `confirmed`: stalls confirmed as the controller would (Stuck held 4 s, gaps up to 0.4 s),
//!   of the stalled trials, and the mean latency from the onset of the stall;
//! - `false S`: Stuck verdicts while the rover really moves, and the longest run of them (s);
//!   `false conf`: false confirmations (a deployment on a moving rover);
//! - `M by ground / horizon / landmarks`: stalled frames judged Moving, by the first criterion
//!   that failed;
//! - `filtered`: frames the variant filtered; `filter us`: the filter's median time per frame
//!   (wall clock, this process).
//!
//! Every frame, `Pipeline::process` with the default parameters must give exactly the report of
//! the raw variant (a pipeline without denoising), and a pipeline with
//! `DenoiseParams::low_light()` exactly the report of the `box3 all ..., avg 8, needs landmarks`
//! variant, so the numbers are what the pipeline gives with the same wiring.
//!
//! ```text
//! cargo run --release -p rover-sim --example low_light [-- --seeds N --lights 5,50,100
//!     --courses LIST --duration S --plain-duration S --frozen N --rule-threshold R,...
//!     --per-course --signature]
//! ```

use rover_sim::course::{Course, ZoneKind};
use rover_sim::legs::LegState;
use rover_sim::physics::{MotorState, Rover, RoverParams};
use rover_sim::render::{Lighting, Pose, RenderParams, Renderer, twin_camera};
use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::Instant;
use terrain_core::denoise::{Denoise, DenoiseParams, FrameAverage, denoise, noise_sigma};
use terrain_core::frame::{GrayImage, GrayView};
use terrain_core::ground::{GroundSignature, ground_signature};
use terrain_core::horizon::find_horizon;
use terrain_core::landmarks::landmark_mask;
use terrain_core::motion::{
    Check, Criterion, FrameFeatures, ImmobilityDetector, UnknownReason, Verdict, VerdictKind,
};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::regions::{Region, RegionScratch, connected_components};

type Res<T> = Result<T, String>;

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Which stages read the filtered frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Feed {
    /// Only the landmark threshold (and the regions' grey means); signature and horizon raw.
    Landmarks,
    /// The horizon and landmark tests (derived from the raw frame's signature).
    Tests,
    /// Every stage.
    All,
}

/// When the filter runs.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rule {
    Always,
    /// `DenoiseParams::filter_for` with these `min_relative_std` and `min_relative_noise`.
    Noisy(f64, f64),
}

#[derive(Debug, Clone, Copy)]
struct Variant {
    filter: Denoise,
    feed: Feed,
    rule: Rule,
    /// `DenoiseParams::temporal_frames` (1: none).
    temporal: u32,
    /// `DenoiseParams::require_landmarks`.
    strict: bool,
}

impl Variant {
    fn name(&self) -> String {
        if self.filter == Denoise::Off {
            return "raw".into();
        }
        let feed = match self.feed {
            Feed::Landmarks => "lm",
            Feed::Tests => "tests",
            Feed::All => "all",
        };
        let base = match self.rule {
            Rule::Always => format!("{} {feed}", self.filter),
            Rule::Noisy(t, 0.0) => format!("{} {feed} if s/A>={t}", self.filter),
            Rule::Noisy(t, n) => format!("{} {feed} if s/A>={t}, noise/A>={n}", self.filter),
        };
        let temporal = if self.temporal > 1 {
            format!(", avg {}", self.temporal)
        } else {
            String::new()
        };
        let strict = if self.strict { ", needs landmarks" } else { "" };
        format!("{base}{temporal}{strict}")
    }
}

/// The controller's confirmation of a stall (rover-hal's `ReconfigController::judge`).
#[derive(Debug, Default)]
struct Confirmer {
    since: Option<f64>,
    last_stuck: f64,
}

const CONFIRM_S: f64 = 4.0;
const GAP_S: f64 = 0.4;

impl Confirmer {
    /// Feeds a verdict; true when a Stuck run has now held `CONFIRM_S`.
    fn feed(&mut self, v: &Verdict) -> bool {
        let t = v.timestamp;
        if v.kind == VerdictKind::Stuck {
            let since = *self.since.get_or_insert(t);
            self.last_stuck = t;
            t - since >= CONFIRM_S
        } else {
            if t - self.last_stuck > GAP_S {
                self.since = None;
            }
            false
        }
    }
    fn reset(&mut self) {
        *self = Confirmer::default();
    }
}

/// Counters of one variant over many trials.
#[derive(Debug, Default, Clone)]
struct Stats {
    landmarks: Vec<f64>,
    jitter: Vec<f64>,
    stalled: [u64; 3],
    /// Stalled frames judged Moving, by the first criterion that failed: ground, horizon,
    /// landmarks.
    failed: [u64; 3],
    stalled_trials: u64,
    confirmed: u64,
    latency: Vec<f64>,
    moving_frames: u64,
    false_stuck: u64,
    longest_false: f64,
    false_confirmed: u64,
    filter_us: Vec<f64>,
    filtered_frames: u64,
    frames: u64,
}

impl Stats {
    fn merge(&mut self, o: &Stats) {
        self.landmarks.extend_from_slice(&o.landmarks);
        self.jitter.extend_from_slice(&o.jitter);
        for i in 0..3 {
            self.stalled[i] += o.stalled[i];
            self.failed[i] += o.failed[i];
        }
        self.stalled_trials += o.stalled_trials;
        self.confirmed += o.confirmed;
        self.latency.extend_from_slice(&o.latency);
        self.moving_frames += o.moving_frames;
        self.false_stuck += o.false_stuck;
        self.longest_false = self.longest_false.max(o.longest_false);
        self.false_confirmed += o.false_confirmed;
        self.filter_us.extend_from_slice(&o.filter_us);
        self.filtered_frames += o.filtered_frames;
        self.frames += o.frames;
    }
}

fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    Some(s[((s.len() - 1) as f64 * q).round() as usize])
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// One variant's vision state: the stage kernels composed as the pipeline composes them, with
/// the filtered frame fed where the variant says.
struct Judge {
    variant: Variant,
    params: PipelineParams,
    filtered: GrayImage,
    mask: GrayImage,
    scratch: RegionScratch,
    regions: Vec<Region>,
    average: FrameAverage,
    detector: ImmobilityDetector,
    confirmer: Confirmer,
    stats: Stats,
    /// The frozen episodes' counters.
    frozen: Stats,
    false_run_start: Option<f64>,
    confirmed_this_trial: bool,
}

impl Judge {
    fn new(variant: Variant, w: usize, h: usize) -> Res<Judge> {
        let params = PipelineParams::default();
        Ok(Judge {
            variant,
            params,
            filtered: GrayImage::new(w, h).map_err(err)?,
            mask: GrayImage::new(w, h).map_err(err)?,
            scratch: RegionScratch::default(),
            regions: Vec::new(),
            average: FrameAverage::new(),
            detector: ImmobilityDetector::new(params.detector).map_err(err)?,
            confirmer: Confirmer::default(),
            stats: Stats::default(),
            frozen: Stats::default(),
            false_run_start: None,
            confirmed_this_trial: false,
        })
    }

    fn reset(&mut self) {
        self.detector.reset();
        self.average.reset();
        self.confirmer.reset();
        self.false_run_start = None;
        self.confirmed_this_trial = false;
    }

    /// Judges one raw frame; returns the verdict and the raw frame's signature.
    fn process(&mut self, raw: GrayView<'_>, t: f64) -> Res<(Verdict, GroundSignature)> {
        let p = &self.params;
        let raw_sig = ground_signature(raw, &p.ground).map_err(err)?;
        let (min_relative_std, min_relative_noise) = match self.variant.rule {
            Rule::Always => (0.0, 0.0),
            Rule::Noisy(s, n) => (s, n),
        };
        let rule = DenoiseParams {
            filter: self.variant.filter,
            min_relative_std,
            min_relative_noise,
            ..DenoiseParams::default()
        };
        let on = rule.filter_for(raw, &raw_sig, &p.ground).map_err(err)? != Denoise::Off;
        if on {
            let start = Instant::now();
            denoise(raw, &mut self.filtered, self.variant.filter).map_err(err)?;
            self.stats
                .filter_us
                .push(start.elapsed().as_secs_f64() * 1e6);
            self.stats.filtered_frames += 1;
        }
        self.stats.frames += 1;
        let feed = if on { Some(self.variant.feed) } else { None };
        let mut sig = if feed == Some(Feed::All) {
            ground_signature(self.filtered.view(), &p.ground).map_err(err)?
        } else {
            raw_sig
        };
        // The temporal average of the filtered frames (after the signature, as the pipeline
        // does it); an unfiltered frame ends the run.
        if on && self.variant.temporal > 1 {
            sig = self
                .average
                .smooth(&mut self.filtered, &sig, self.variant.temporal)
                .map_err(err)?;
        } else if !on {
            self.average.reset();
        }
        let filtered = self.filtered.view();
        let (hz_src, lm_src) = match feed {
            None => (raw, raw),
            Some(Feed::Landmarks) => (raw, filtered),
            Some(Feed::Tests | Feed::All) => (filtered, filtered),
        };
        let horizon = find_horizon(hz_src, &sig, &p.horizon)
            .map_err(err)?
            .map(|h| h.row);
        landmark_mask(lm_src, &sig, horizon, &p.landmarks, &mut self.mask).map_err(err)?;
        connected_components(
            self.mask.view(),
            lm_src,
            &p.regions,
            &mut self.scratch,
            &mut self.regions,
            None,
        )
        .map_err(err)?;
        let mut verdict = self
            .detector
            .update(&FrameFeatures {
                timestamp: t,
                signature: sig,
                horizon,
                landmarks: &self.regions,
            })
            .map_err(err)?;
        if on
            && self.variant.strict
            && verdict.kind == VerdictKind::Stuck
            && verdict.evidence.landmarks == Check::Skipped
        {
            verdict.kind = VerdictKind::Unknown;
            verdict.unknown_reason = Some(UnknownReason::NoLandmarks);
        }
        let min_area = p.detector.min_landmark_area;
        let n = self.regions.iter().filter(|r| r.area >= min_area).count();
        self.stats.landmarks.push(n as f64);
        Ok((verdict, raw_sig))
    }

    /// Books a verdict against the truth: `stall_age` is how long the rover has been stalled
    /// (`None` while it moves).
    fn book(&mut self, v: &Verdict, stall_age: Option<f64>, stall_onset: Option<f64>) {
        let confirmed = self.confirmer.feed(v);
        let s = &mut self.stats;
        match stall_age {
            None => {
                s.moving_frames += 1;
                if v.kind == VerdictKind::Stuck {
                    s.false_stuck += 1;
                    let start = *self.false_run_start.get_or_insert(v.timestamp);
                    s.longest_false = s.longest_false.max(v.timestamp - start + 0.1);
                } else {
                    self.false_run_start = None;
                }
                if confirmed {
                    s.false_confirmed += 1;
                    self.confirmer.reset();
                }
            }
            Some(age) => {
                self.false_run_start = None;
                if age >= self.params.detector.tau + 0.2 {
                    let k = match v.kind {
                        VerdictKind::Stuck => 0,
                        VerdictKind::Moving => 1,
                        VerdictKind::Unknown => 2,
                    };
                    s.stalled[k] += 1;
                    let c = match v.evidence.first_failed() {
                        Some(Criterion::Ground) => Some(0),
                        Some(Criterion::Horizon) => Some(1),
                        Some(Criterion::Landmarks) => Some(2),
                        None => None,
                    };
                    if let Some(c) = c {
                        s.failed[c] += 1;
                    }
                    if let Some(m) = v.evidence.median_motion_px {
                        s.jitter.push(m);
                    }
                }
                if confirmed && !self.confirmed_this_trial {
                    self.confirmed_this_trial = true;
                    s.confirmed += 1;
                    if let Some(onset) = stall_onset {
                        s.latency.push(v.timestamp - onset);
                    }
                }
            }
        }
    }
}

fn course(name: &str) -> Res<Course> {
    match name {
        "plain-tile" => Course::uniform(name, ZoneKind::Tile, 25.0),
        "plain-solid" => Course::uniform(name, ZoneKind::Solid, 25.0),
        _ => Course::builtin(name),
    }
    .map_err(err)
}

struct Config {
    seeds: u64,
    lights: Vec<u32>,
    courses: Vec<String>,
    duration: f64,
    plain_duration: f64,
    thresholds: Vec<f64>,
    per_course: bool,
    signature: bool,
    frozen: usize,
}

fn parse() -> Res<Config> {
    let mut c = Config {
        seeds: 4,
        lights: vec![5, 50, 100],
        courses: [
            "tile-obstacle",
            "sand",
            "solid-then-dune",
            "plain-tile",
            "plain-solid",
        ]
        .map(String::from)
        .to_vec(),
        duration: 40.0,
        plain_duration: 120.0,
        thresholds: vec![0.14],
        per_course: false,
        signature: false,
        frozen: 3,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--seeds" => c.seeds = val()?.parse().map_err(err)?,
            "--lights" => {
                c.lights = val()?
                    .split(',')
                    .map(|s| s.parse().map_err(err))
                    .collect::<Res<_>>()?
            }
            "--courses" => c.courses = val()?.split(',').map(String::from).collect(),
            "--duration" => c.duration = val()?.parse().map_err(err)?,
            "--plain-duration" => c.plain_duration = val()?.parse().map_err(err)?,
            "--rule-threshold" => {
                c.thresholds = val()?
                    .split(',')
                    .map(|s| s.parse().map_err(err))
                    .collect::<Res<_>>()?
            }
            "--per-course" => c.per_course = true,
            "--signature" => c.signature = true,
            "--frozen" => c.frozen = val()?.parse().map_err(err)?,
            _ => return Err(format!("unknown argument {a}")),
        }
    }
    Ok(c)
}

fn variants(thresholds: &[f64]) -> Vec<Variant> {
    let mut v = vec![Variant {
        filter: Denoise::Off,
        feed: Feed::Landmarks,
        rule: Rule::Always,
        temporal: 1,
        strict: false,
    }];
    for filter in [
        Denoise::Box3,
        Denoise::Gauss3,
        Denoise::Median3,
        Denoise::Gauss5,
    ] {
        for feed in [Feed::Landmarks, Feed::Tests, Feed::All] {
            v.push(Variant {
                filter,
                feed,
                rule: Rule::Always,
                temporal: 1,
                strict: false,
            });
        }
    }
    // The default rule is always measured: the pipeline check compares with it.
    let d = DenoiseParams::default();
    let mut rules = vec![Rule::Noisy(d.min_relative_std, d.min_relative_noise)];
    for &t in thresholds {
        for rule in [Rule::Noisy(t, 0.0), Rule::Noisy(t, d.min_relative_noise)] {
            if !rules.contains(&rule) {
                rules.push(rule);
            }
        }
    }
    for rule in rules {
        for filter in [Denoise::Box3, Denoise::Gauss5] {
            v.push(Variant {
                filter,
                feed: Feed::All,
                rule,
                temporal: 1,
                strict: false,
            });
        }
    }
    // The default rule averaged over frames, with and without landmarks required; the last
    // one is `DenoiseParams::low_light()` (the pipeline check compares with it).
    let rule = Rule::Noisy(d.min_relative_std, d.min_relative_noise);
    for (temporal, strict) in [
        (4, false),
        (8, false),
        (1, true),
        (4, true),
        (16, true),
        (8, true),
    ] {
        v.push(Variant {
            filter: d.filter,
            feed: Feed::All,
            rule,
            temporal,
            strict,
        });
    }
    v
}

/// Whether `v` is the variant `DenoiseParams::low_light()` describes.
fn is_low_light(v: &Variant) -> bool {
    let d = DenoiseParams::low_light();
    v.filter == d.filter
        && v.feed == Feed::All
        && v.rule == Rule::Noisy(d.min_relative_std, d.min_relative_noise)
        && v.temporal == d.temporal_frames
        && v.strict == d.require_landmarks
}

/// Raw ground signatures seen, per course and light: (s_g / A_g) samples.
type SigLog = BTreeMap<(String, u32), (Vec<f64>, Vec<f64>, Vec<f64>)>;

fn run_trial(
    cfg: &Config,
    name: &str,
    light: u32,
    seed: u64,
    judges: &mut [Judge],
    checks: &mut [Pipeline; 2],
    sigs: &mut SigLog,
) -> Res<()> {
    // Without denoising, and with `DenoiseParams::low_light()`.
    let [check, check_low] = checks;
    let (w, h) = (200, 150);
    let base = course(name)?;
    let plain = name.starts_with("plain");
    let rock_seed = base.rocks.seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let course = base.with_seed(rock_seed);
    let render = RenderParams {
        lighting: Lighting::thesis_percent(light).map_err(err)?,
        seed,
        ..RenderParams::default()
    };
    let mut renderer =
        Renderer::new(twin_camera(w, h).map_err(err)?, &course, render).map_err(err)?;
    let mut rover = Rover::on_course(RoverParams::default(), &course).map_err(err)?;
    let mut frame = GrayImage::new(w, h).map_err(err)?;
    for j in judges.iter_mut() {
        j.reset();
    }
    check.reset_detector();
    check_low.reset_detector();
    let duration = if plain {
        cfg.plain_duration
    } else {
        cfg.duration
    };
    let dt = 0.01;
    let steps_per_frame = 10;
    let motors = MotorState::duty(0.5);
    let legs = LegState::default();
    let mut stall_onset: Option<f64> = None;
    let frames = (duration / (dt * steps_per_frame as f64)).round() as u64;
    let mut poses = Vec::new();
    for k in 0..frames {
        let mut truth = None;
        for _ in 0..steps_per_frame {
            truth = Some(rover.step(&course, &motors, &legs, dt).map_err(err)?);
        }
        let truth = truth.ok_or("no physics step")?;
        let t = k as f64 * 0.1;
        if truth.stuck {
            stall_onset.get_or_insert(t);
        } else {
            stall_onset = None;
            if k % FROZEN_EVERY == FROZEN_EVERY / 2 && poses.len() < cfg.frozen {
                poses.push(Pose::from(rover.state()));
            }
        }
        renderer
            .render(&Pose::from(rover.state()), k, &mut frame)
            .map_err(err)?;
        let stall_age = stall_onset.map(|o| t - o);
        let report = check.process(frame.view(), t).map_err(err)?.clone();
        let low = check_low.process(frame.view(), t).map_err(err)?.clone();
        let mut matched = false;
        let mut low_matched = false;
        for (i, j) in judges.iter_mut().enumerate() {
            let (v, raw_sig) = j.process(frame.view(), t)?;
            // The pipeline (without denoising, or with the default rule once it has one) must
            // give exactly the composed kernels' report.
            let d = DenoiseParams::default();
            let default_rule = j.variant.filter == d.filter
                && j.variant.feed == Feed::All
                && j.variant.rule == Rule::Noisy(d.min_relative_std, d.min_relative_noise);
            if (i == 0 || default_rule) && v == report.verdict && j.regions == report.regions {
                matched = true;
            }
            if is_low_light(&j.variant) && v == low.verdict && j.regions == low.regions {
                low_matched = true;
            }
            if i == 0 {
                let e = sigs.entry((name.to_string(), light)).or_default();
                e.0.push(raw_sig.std / raw_sig.mean.max(1e-9));
                e.1.push(raw_sig.mean);
                let first = h - j.params.ground.rows_for(h).map_err(err)?;
                if let Some(sigma) = noise_sigma(frame.view(), first) {
                    e.2.push(sigma / raw_sig.mean.max(1e-9));
                }
            }
            j.book(&v, stall_age, stall_onset);
        }
        if !matched || !low_matched {
            return Err(format!(
                "the composed kernels differ from Pipeline::process at {name} {light} % seed {seed} t {t}"
            ));
        }
    }
    if stall_onset.is_some() {
        for j in judges.iter_mut() {
            j.stats.stalled_trials += 1;
        }
    }
    // The rover frozen where it drove: fresh noise every frame, nothing else changes.
    for j in judges.iter_mut() {
        std::mem::swap(&mut j.stats, &mut j.frozen);
    }
    let mut k = frames;
    for pose in &poses {
        for j in judges.iter_mut() {
            j.reset();
        }
        for i in 0..FROZEN_FRAMES {
            let t = i as f64 * 0.1;
            renderer.render(pose, k, &mut frame).map_err(err)?;
            k += 1;
            for j in judges.iter_mut() {
                let (v, _) = j.process(frame.view(), t)?;
                j.book(&v, Some(t), Some(0.0));
            }
        }
        for j in judges.iter_mut() {
            j.stats.stalled_trials += 1;
        }
    }
    for j in judges.iter_mut() {
        std::mem::swap(&mut j.stats, &mut j.frozen);
    }
    Ok(())
}

/// Frames between the poses kept for the frozen episodes (5 s at 10 fps).
const FROZEN_EVERY: u64 = 50;
/// Frames of one frozen episode (12 s).
const FROZEN_FRAMES: u64 = 120;

fn table(title: &str, rows: &[(String, Stats)]) {
    println!("\n### {title}\n");
    println!(
        "| variant | landmarks | jitter px (median, p90) | stalled S / M / U | M by ground / horizon / landmarks | confirmed, latency s | false S (of moving frames), longest s | false conf | filtered | filter us |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, s) in rows {
        let n = s.stalled.iter().sum::<u64>().max(1) as f64;
        let pct = |k: usize| 100.0 * s.stalled[k] as f64 / n;
        let lat = if s.latency.is_empty() {
            "-".into()
        } else {
            format!(
                "{:.1}",
                s.latency.iter().sum::<f64>() / s.latency.len() as f64
            )
        };
        println!(
            "| {name} | {} | {}, {} | {:.0} / {:.0} / {:.0} % | {} / {} / {} | {}/{}, {lat} | {} ({}), {:.1} | {} | {:.0} % | {} |",
            fmt_opt(quantile(&s.landmarks, 0.5), 0),
            fmt_opt(quantile(&s.jitter, 0.5), 1),
            fmt_opt(quantile(&s.jitter, 0.9), 1),
            pct(0),
            pct(1),
            pct(2),
            s.failed[0],
            s.failed[1],
            s.failed[2],
            s.confirmed,
            s.stalled_trials,
            s.false_stuck,
            s.moving_frames,
            s.longest_false,
            s.false_confirmed,
            100.0 * s.filtered_frames as f64 / s.frames.max(1) as f64,
            fmt_opt(quantile(&s.filter_us, 0.5), 1),
        );
    }
}

fn run() -> Res<()> {
    let cfg = parse()?;
    let vs = variants(&cfg.thresholds);
    let started = Instant::now();
    // (course, light) -> per-variant stats.
    let mut all: BTreeMap<(String, u32), Vec<Stats>> = BTreeMap::new();
    let mut frozen: BTreeMap<(String, u32), Vec<Stats>> = BTreeMap::new();
    let mut sigs = SigLog::new();
    let mut checks = [
        Pipeline::new(PipelineParams::default()).map_err(err)?,
        Pipeline::new(PipelineParams {
            denoise: DenoiseParams::low_light(),
            ..PipelineParams::default()
        })
        .map_err(err)?,
    ];
    for name in &cfg.courses {
        for &light in &cfg.lights {
            let mut judges = vs
                .iter()
                .map(|&v| Judge::new(v, 200, 150))
                .collect::<Res<Vec<_>>>()?;
            for seed in 1..=cfg.seeds {
                run_trial(&cfg, name, light, seed, &mut judges, &mut checks, &mut sigs)?;
            }
            frozen.insert(
                (name.clone(), light),
                judges.iter().map(|j| j.frozen.clone()).collect(),
            );
            all.insert(
                (name.clone(), light),
                judges.into_iter().map(|j| j.stats).collect(),
            );
        }
    }
    println!(
        "# Denoising before the landmark threshold ({} seeds, courses {}; {:.0} s)",
        cfg.seeds,
        cfg.courses.join(", "),
        started.elapsed().as_secs_f64()
    );
    if cfg.signature {
        println!("\n### Raw ground window: s_g / A_g, A_g, noise sigma / A_g (p10, median, p90)\n");
        for ((c, l), (ratio, mean, noise)) in &sigs {
            let q = |v: &[f64], d| {
                [0.1, 0.5, 0.9]
                    .map(|p| fmt_opt(quantile(v, p), d))
                    .join(", ")
            };
            println!(
                "- {c} {l} %: s_g / A_g {}; A_g {}; noise / A_g {}",
                q(ratio, 3),
                q(mean, 0),
                q(noise, 3)
            );
        }
    }
    for (what, all) in [
        ("drives and stalls", &all),
        ("frozen where it drove", &frozen),
    ] {
        report(&cfg, &vs, what, all);
    }
    Ok(())
}

fn report(cfg: &Config, vs: &[Variant], what: &str, all: &BTreeMap<(String, u32), Vec<Stats>>) {
    println!("\n## {what}");
    for &light in &cfg.lights {
        let mut merged = vec![Stats::default(); vs.len()];
        for ((c, l), stats) in all {
            if *l != light {
                continue;
            }
            for (m, s) in merged.iter_mut().zip(stats) {
                m.merge(s);
            }
            if cfg.per_course {
                let rows: Vec<(String, Stats)> = vs
                    .iter()
                    .map(|v| v.name())
                    .zip(stats.iter().cloned())
                    .collect();
                table(&format!("{c}, {light} % light"), &rows);
            }
        }
        let rows: Vec<(String, Stats)> = vs.iter().map(|v| v.name()).zip(merged).collect();
        table(&format!("{what}: all courses, {light} % light"), &rows);
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("low_light: {e}");
            ExitCode::FAILURE
        }
    }
}
