//! The thesis's experiment (Tables 3 and 4) in the twin: 3 terrains x 3 lights x N trials, with
//! the six-leg and the four-leg gait. Prints the per-trial table and a per-cell summary as
//! markdown; `--csv` prints CSV instead; `--totals` prints one line per terrain and light,
//! summed over gaits and trials (the table in rover-sim's README).
//!
//! ```text
//! cargo run --release -p rover-sim --example experiment [-- --trials N --duration S --csv
//!     --totals --threads N --courses LIST --lights LIST --gaits LIST --thesis --confirm S
//!     --restall-window S --restall-confirm S --escalation N --mobility-confirm S
//!     --unmatched N --min-area N --min-contrast C --require-landmarks yes|no --denoise
//!     --low-light --temporal K --dim-landmarks yes|no --denoise-filter NAME]
//! ```
//!
//! `--courses` takes built-in course names and `plain-tile` / `plain-solid` (25 m of floor with
//! the default rocks and no barrier: a drive on which the legs must never deploy). `--thesis`
//! runs the detector and controller as the thesis describes them
//! ([`DetectorParams::thesis`], [`ReconfigParams::thesis`]: no confirmation time, no re-stall
//! rule); the flags after it change single parameters (`--restall-window`, `--restall-confirm`,
//! `--escalation` and `--mobility-confirm` set the controller's `restall_window_s`,
//! `restall_confirm_s`, `escalation_cycles` and `mobility_confirm_s`). `--denoise` turns on
//! the pipeline's denoising of noisy frames ([`DenoiseParams::default`]: a 3x3 box on frames
//! whose ground window is noisy, such as the twin's 5 % light); `--low-light` the rule for dim
//! light ([`DenoiseParams::low_light`]: the same box, the filtered frames averaged over 8
//! frames, and landmarks required on them). `--temporal K`, `--dim-landmarks yes|no` and
//! `--denoise-filter NAME` change the rule's `temporal_frames`, `require_landmarks` and
//! `filter` (the default rule's when neither `--denoise` nor `--low-light` came first).

use rover_hal::gait::BuiltinGait;
use rover_hal::reconfig::ReconfigParams;
use rover_sim::course::{Course, ZoneKind};
use rover_sim::experiment::{
    ExperimentConfig, TrialRow, run_experiment, summary_markdown, to_csv, to_markdown,
};
use std::fmt::Write as _;
use std::process::ExitCode;
use std::time::Instant;
use terrain_core::denoise::{Denoise, DenoiseParams};
use terrain_core::motion::DetectorParams;

#[derive(Default)]
struct Output {
    csv: bool,
    totals: bool,
}

fn course(name: &str) -> Result<Course, String> {
    match name {
        "plain-tile" => Course::uniform(name, ZoneKind::Tile, 25.0),
        "plain-solid" => Course::uniform(name, ZoneKind::Solid, 25.0),
        _ => Course::builtin(name),
    }
    .map_err(|e| e.to_string())
}

fn list<T>(v: &str, f: impl Fn(&str) -> Result<T, String>) -> Result<Vec<T>, String> {
    v.split(',').map(|s| f(s.trim())).collect()
}

fn parse_args(config: &mut ExperimentConfig) -> Result<Output, String> {
    let mut out = Output::default();
    let (mut temporal, mut filter, mut dim_landmarks) = (None, None, None);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        let bad = |e: std::num::ParseIntError| e.to_string();
        let detector = &mut config.base.vision.detector;
        match arg.as_str() {
            "--trials" => config.trials = value()?.parse().map_err(bad)?,
            "--duration" => {
                config.base.duration_s = value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--threads" => config.threads = value()?.parse().map_err(bad)?,
            "--courses" => config.courses = list(&value()?, course)?,
            "--lights" => {
                config.lighting_percent = list(&value()?, |s| s.parse().map_err(bad))?;
            }
            "--gaits" => {
                config.gaits = list(&value()?, |s| {
                    BuiltinGait::from_name(s).ok_or(format!("no built-in gait `{s}`"))
                })?;
            }
            "--thesis" => {
                *detector = DetectorParams::thesis();
                config.base.controller = ReconfigParams::thesis();
                config.base.confirm_stuck_s = 0.0;
            }
            "--confirm" => {
                config.base.confirm_stuck_s = value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--restall-window" => {
                config.base.controller.restall_window_s =
                    value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--restall-confirm" => {
                config.base.controller.restall_confirm_s =
                    value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--escalation" => {
                config.base.controller.escalation_cycles = value()?.parse().map_err(bad)?
            }
            "--mobility-confirm" => {
                config.base.controller.mobility_confirm_s =
                    value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--unmatched" => detector.max_unmatched_landmarks = value()?.parse().map_err(bad)?,
            "--min-area" => detector.min_landmark_area = value()?.parse().map_err(bad)?,
            "--min-contrast" => {
                detector.min_landmark_contrast = value()?.parse().map_err(|e| format!("{e}"))?
            }
            "--require-landmarks" => {
                detector.require_landmarks = match value()?.as_str() {
                    "yes" => true,
                    "no" => false,
                    v => return Err(format!("--require-landmarks {v}: yes or no")),
                }
            }
            "--denoise" => config.base.vision.denoise = DenoiseParams::default(),
            "--low-light" => config.base.vision.denoise = DenoiseParams::low_light(),
            "--temporal" => temporal = Some(value()?.parse().map_err(bad)?),
            "--dim-landmarks" => {
                dim_landmarks = Some(match value()?.as_str() {
                    "yes" => true,
                    "no" => false,
                    v => return Err(format!("--dim-landmarks {v}: yes or no")),
                })
            }
            "--denoise-filter" => {
                filter = Some(value()?.parse::<Denoise>().map_err(|e| e.to_string())?)
            }
            "--csv" => out.csv = true,
            "--totals" => out.totals = true,
            _ => return Err(format!("unknown argument `{arg}`")),
        }
    }
    // `--temporal` and `--denoise-filter` change the denoising rule (the default rule when
    // `--denoise` was not given).
    if temporal.is_some() || filter.is_some() || dim_landmarks.is_some() {
        let d = &mut config.base.vision.denoise;
        if d.filter == Denoise::Off {
            *d = DenoiseParams::default();
        }
        if let Some(k) = temporal {
            d.temporal_frames = k;
        }
        if let Some(f) = filter {
            d.filter = f;
        }
        if let Some(r) = dim_landmarks {
            d.require_landmarks = r;
        }
        d.validate().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// One line per (terrain, light): sums over gaits and trials.
fn totals_markdown(rows: &[TrialRow]) -> String {
    let mut cells: Vec<(&str, u32, Vec<&TrialRow>)> = Vec::new();
    for r in rows {
        let l = &r.label;
        match cells
            .iter_mut()
            .find(|c| c.0 == l.course && c.1 == l.lighting_percent)
        {
            Some(c) => c.2.push(r),
            None => cells.push((&l.course, l.lighting_percent, vec![r])),
        }
    }
    let mut out = String::from(
        "| Terrain | Light | Trials | False stuck verdicts | Longest false run (s) \
         | False deployments | Missed stuck | Mean latency (s) | Unknown | Deployments \
         | Continued progress |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (course, percent, rs) in cells {
        let m = || rs.iter().map(|r| &r.metrics);
        let lat: Vec<f64> = m().filter_map(|m| m.detection_latency_mean_s).collect();
        let latency = if lat.is_empty() {
            "-".to_string()
        } else {
            format!("{:.2}", lat.iter().sum::<f64>() / lat.len() as f64)
        };
        let longest = m()
            .filter_map(|m| m.longest_false_stuck_run_s)
            .reduce(f64::max)
            .map_or("-".to_string(), |v| format!("{v:.1}"));
        let _ = writeln!(
            out,
            "| {course} | {percent} % | {} | {} | {longest} | {} | {} | {latency} | {} | {} | {}/{} |",
            rs.len(),
            m().map(|m| m.false_stuck_verdicts).sum::<usize>(),
            m().map(|m| m.false_deployments).sum::<u32>(),
            m().map(|m| m.missed_stuck).sum::<usize>(),
            m().map(|m| m.unknown_verdicts).sum::<usize>(),
            m().map(|m| m.deployments).sum::<u32>(),
            m().filter(|m| m.continued_progress).count(),
            rs.len(),
        );
    }
    out
}

fn main() -> ExitCode {
    let mut config = match ExperimentConfig::thesis() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let output = match parse_args(&mut config) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            eprintln!(
                "usage: experiment [--trials N] [--duration S] [--threads N] [--csv] [--totals] \
                 [--courses LIST] [--lights LIST] [--gaits LIST] [--thesis] [--confirm S] \
                 [--restall-window S] [--restall-confirm S] [--escalation N] \
                 [--mobility-confirm S] [--unmatched N] \
                 [--min-area N] [--min-contrast C] \
                 [--require-landmarks yes|no] [--denoise] [--low-light] [--temporal K] \
                 [--dim-landmarks yes|no] \
                 [--denoise-filter box3|gauss3|median3|gauss5]"
            );
            return ExitCode::FAILURE;
        }
    };
    let start = Instant::now();
    let rows = match run_experiment(&config) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("experiment failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    if output.csv {
        print!("{}", to_csv(&rows));
    } else if output.totals {
        print!("{}", totals_markdown(&rows));
    } else {
        println!("{}", to_markdown(&rows));
        println!("### Summary per cell\n");
        println!("{}", summary_markdown(&rows));
    }
    eprintln!(
        "{} trials in {:.1} s of real time",
        rows.len(),
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
