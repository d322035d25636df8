//! The immobility detector (thesis Section 2.2): frame summaries over time to a [`Verdict`].
//!
//! Per frame the caller hands over its features ([`FrameFeatures`]: the ground signature, the
//! horizon row, the landmark regions) with a timestamp from its own clock. The detector keeps a
//! compact summary of each frame in a ring it recycles, and compares the current frame with the
//! *reference*: the newest stored summary at least `tau` seconds older. The criteria, in the
//! thesis's priority order:
//!
//! 1. **Ground**: the ground mean `A_g` changed by at most `alpha` grey levels.
//! 2. **Horizon**: the horizon row moved by at most [`DetectorParams::horizon_tolerance_rows`].
//!    Skipped when neither frame has a horizon in view; a horizon that appears or disappears is
//!    a change.
//! 3. **Landmarks**: the landmark regions of the two frames (faint ones left out:
//!    [`DetectorParams::min_landmark_contrast`]), matched one to one (greedy nearest
//!    centroid among pairs of similar area), moved by at most
//!    [`DetectorParams::landmark_tolerance_px`], and the two sets agree (a landmark without a
//!    partner is a change). Skipped when neither frame has a landmark.
//!
//! All criteria hold: [`VerdictKind::Stuck`]. Any fails: [`VerdictKind::Moving`]. No reference
//! yet, or nothing but the ground to judge by (no horizon and no landmark in either frame: the
//! thesis's featureless-terrain limit, the Table 3 trial that read "immobile" with "no
//! surroundings"): [`VerdictKind::Unknown`] with an [`UnknownReason`].
//!
//! **Where this differs from the thesis's Java** (Appendix A): its third criterion only checks
//! that some region of at least 8 pixels exists in the current frame; it never compares with an
//! earlier frame, so any scene with a rock read "stuck" once criteria 1 and 2 held. Here the
//! landmarks are compared with the reference frame's. The Java also takes its reference 2 to
//! 3 s into each 5 s window and judges only at the window's end, so it compares frames 2 to 3 s
//! apart once every 5 s; here every frame is judged against the newest frame at least `tau` old.
//!
//! Lighting: criterion 1 reads a change of the ground mean as motion. A lighting change that
//! moves `A_g` by at most `alpha` (and leaves the landmark mask alone) keeps a stuck rover
//! `Stuck`; a larger one reads as `Moving`. That errs on the safe side (no leg deployment).
//!
//! ```
//! use terrain_core::ground::GroundSignature;
//! use terrain_core::motion::{DetectorParams, FrameFeatures, ImmobilityDetector, VerdictKind};
//! use terrain_core::regions::{BBox, Region};
//!
//! let mut detector = ImmobilityDetector::new(DetectorParams::default())?;
//! let rock = Region {
//!     area: 40,
//!     bbox: BBox { x0: 90, y0: 100, x1: 97, y1: 104 },
//!     centroid: (93.5, 102.0),
//!     mean: 40.0,
//! };
//! let signature = GroundSignature { mean: 120.0, std: 6.0, count: 5000 };
//! let mut last = None;
//! for i in 0..=60 {
//!     // A frozen scene at 10 fps.
//!     let landmarks = [rock];
//!     let features = FrameFeatures {
//!         timestamp: i as f64 * 0.1,
//!         signature,
//!         horizon: Some(40),
//!         landmarks: &landmarks,
//!     };
//!     last = Some(detector.update(&features)?);
//! }
//! assert_eq!(last.map(|v| v.kind), Some(VerdictKind::Stuck));
//! # Ok::<(), terrain_core::Error>(())
//! ```

use core::cmp::Ordering;

use crate::camera::CameraModel;
use crate::error::{Error, Result};
use crate::ground::GroundSignature;
use crate::regions::Region;

/// The most landmarks a summary can keep ([`DetectorParams::max_landmarks`]).
pub const MAX_LANDMARKS_LIMIT: usize = 64;
/// The most summaries the history can hold ([`DetectorParams::history_len`]).
pub const MAX_HISTORY_LEN: usize = 1 << 16;

/// Parameters of the [`ImmobilityDetector`]. `Default` gives the thesis's values where it has
/// them (`tau`, `alpha`, the horizon tolerance); the landmark tolerances are ours, chosen for
/// the thesis's 200x150 frames (scale the pixel values with the image width), and the
/// allowances the thesis does not have were chosen by measurement on the digital twin
/// (rover-sim's experiment matrix; its README has the table). [`DetectorParams::thesis`] has no
/// allowances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorParams {
    /// `tau`, seconds: how far back the reference frame is (thesis Section 3.2.3, "we chose
    /// tau = 5 seconds"; the Java's `SummedElapsedSec >= 5000`). Finite and `> 0`.
    pub tau: f64,
    /// `alpha`, grey levels: the largest change of the ground mean `A_g` that still counts as no
    /// movement (Section 2.2 criterion 1; the Java's `<= 2`). Finite and `>= 0`.
    pub alpha: f64,
    /// Rows the horizon may move and still count as unmoved (Section 2.2 criterion 2; the Java's
    /// `<= 2`). Finite and `>= 0`.
    pub horizon_tolerance_rows: f64,
    /// Pixels a matched landmark's centroid may move and still count as unmoved (criterion 3;
    /// the thesis gives no figure: 2 px at 200x150). Finite and `>= 0`.
    pub landmark_tolerance_px: f64,
    /// Largest centroid distance, pixels, at which two landmarks of the two frames may be paired
    /// at all. Finite and `> 0`. Pairs farther apart stay unmatched (and so read as a change).
    pub match_radius_px: f64,
    /// Smallest ratio `min(area) / max(area)` for two landmarks to be paired, in `[0, 1]`.
    pub min_area_ratio: f64,
    /// Landmark regions smaller than this many pixels are ignored (the thesis's "specific region
    /// size"; the Java counts 8 pixels). Default 10.
    pub min_landmark_area: u64,
    /// How many of the largest landmark regions a summary keeps, `1..=64`. Default 16.
    pub max_landmarks: usize,
    /// Landmark regions fainter than this are ignored: a region counts only if its mean grey is
    /// at most `(1 - min_landmark_contrast) * A_g`, in `[0, 1]`. Default 0.25 (the landmark
    /// threshold `mu2 = 0.8` admits regions from a contrast of 0.2). A region just past the
    /// threshold exists only where the sensor noise pushes its pixels under it: from frame to
    /// frame it flickers, splits and merges, and reads as movement of a rover that stands still.
    /// On the twin, a rover stalled in a dune (`A_g` 191) sees the tile floor ahead, whose
    /// grout is 153 grey levels against a threshold of 153.06: its grout lines broke into up to
    /// 7 faint pieces per frame that found no partner or the wrong one, and the stall was never
    /// seen (the long run's missed stall). Rocks (contrast 0.65) and the obstacle (0.4 to 0.5)
    /// are far from the limit. Not applied without a ground window (`count` 0). 0 keeps every
    /// region (the thesis).
    pub min_landmark_contrast: f64,
    /// How many landmarks without a partner (in either frame) criterion 3 tolerates, provided
    /// at least one pair matched. Default 2: a landmark appearing at the edge of the view or a
    /// small region flickering in and out no longer reads as movement of a stuck rover (on the
    /// twin's sand at 100 % light, 8 trials: 4 missed stalls with 0, 1 with 2), and on its
    /// drives it added no false deployment. 0 is the thesis (the sets must agree).
    pub max_unmatched_landmarks: usize,
    /// When `true`, a scene with a horizon but no landmark in either frame is `Unknown`
    /// ([`UnknownReason::NoLandmarks`]) rather than judged by the horizon alone. Default `false`
    /// (the thesis), kept by measurement: horizon-only evidence is weak on flat ground (a
    /// distant skyline barely moves while driving, so a stretch without rocks in view reads
    /// Stuck for a moment; the reconfiguration controller's confirmation time rides that out),
    /// but it is often the only evidence at a dune or an obstacle whose face hides the rocks:
    /// with `true` the twin's dune trials at 50 and 100 % light (8 each) missed 8 stalls and
    /// none got past, its obstacle trials missed 4 and half got past. Set
    /// it for scenes with no landmarks at all (a bare floor under a skyline: the thesis's "no
    /// surroundings" trial), where no confirmation time helps.
    pub require_landmarks: bool,
    /// Summaries kept in the history ring, `2..=65536`. Frames are stored at most every
    /// `tau / (history_len - 1)` seconds so the ring always spans `tau`; the reference is thus
    /// between `tau` and `tau` plus about one storage interval old. Default 64.
    pub history_len: usize,
}

impl Default for DetectorParams {
    fn default() -> Self {
        DetectorParams {
            tau: 5.0,
            alpha: 2.0,
            horizon_tolerance_rows: 2.0,
            landmark_tolerance_px: 2.0,
            match_radius_px: 12.0,
            min_area_ratio: 0.5,
            min_landmark_area: 10,
            max_landmarks: 16,
            min_landmark_contrast: 0.25,
            max_unmatched_landmarks: 2,
            require_landmarks: false,
            history_len: 64,
        }
    }
}

impl DetectorParams {
    /// The detector as the thesis describes it, with no allowance for flicker: every kept
    /// landmark must find its partner (`max_unmatched_landmarks = 0`), a horizon alone is
    /// enough evidence for `Stuck` (`require_landmarks = false`), every landmark region counts
    /// however faint (`min_landmark_contrast = 0`), and landmarks count from 10 pixels (the
    /// Java counts regions of 8). The other fields are the defaults.
    pub fn thesis() -> Self {
        DetectorParams {
            min_landmark_area: 10,
            min_landmark_contrast: 0.0,
            max_unmatched_landmarks: 0,
            require_landmarks: false,
            ..DetectorParams::default()
        }
    }

    /// Checks every field's range; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return Err(Error::param(
                "tau",
                self.tau,
                "must be finite and > 0 seconds",
            ));
        }
        let non_negative = [
            ("alpha", self.alpha, "must be finite and >= 0 grey levels"),
            (
                "horizon_tolerance_rows",
                self.horizon_tolerance_rows,
                "must be finite and >= 0 rows",
            ),
            (
                "landmark_tolerance_px",
                self.landmark_tolerance_px,
                "must be finite and >= 0 pixels",
            ),
        ];
        for (name, value, reason) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::param(name, value, reason));
            }
        }
        if !(self.match_radius_px.is_finite() && self.match_radius_px > 0.0) {
            return Err(Error::param(
                "match_radius_px",
                self.match_radius_px,
                "must be finite and > 0 pixels",
            ));
        }
        for (name, value) in [
            ("min_area_ratio", self.min_area_ratio),
            ("min_landmark_contrast", self.min_landmark_contrast),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(Error::param(name, value, "must be in [0, 1]"));
            }
        }
        if !(1..=MAX_LANDMARKS_LIMIT).contains(&self.max_landmarks) {
            return Err(Error::param(
                "max_landmarks",
                self.max_landmarks,
                "must be in 1..=64",
            ));
        }
        if !(2..=MAX_HISTORY_LEN).contains(&self.history_len) {
            return Err(Error::param(
                "history_len",
                self.history_len,
                "must be in 2..=65536",
            ));
        }
        Ok(())
    }
}

/// What one frame gives the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameFeatures<'a> {
    /// Seconds on the caller's clock; finite and non-decreasing from frame to frame.
    pub timestamp: f64,
    /// The ground signature (`A_g`, `s_g`); a `count` of 0 means no ground window, and the
    /// ground criterion is skipped.
    pub signature: GroundSignature,
    /// The horizon row, `None` when no horizon is in view.
    pub horizon: Option<usize>,
    /// The landmark regions below the horizon (any order; the detector keeps the largest).
    pub landmarks: &'a [Region],
}

/// What the detector concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VerdictKind {
    /// The scene changed within `tau`: the rover is moving.
    Moving,
    /// Every criterion held against the frame `tau` seconds earlier: the rover is stuck.
    Stuck,
    /// The scene gives nothing to judge by (no horizon and no landmarks), or there is no
    /// reference frame `tau` seconds old yet.
    Unknown,
}

impl VerdictKind {
    /// The kind's name: `"moving"`, `"stuck"` or `"unknown"` (as the Python binding and the
    /// twin's timeline stream spell it).
    ///
    /// ```
    /// use terrain_core::motion::VerdictKind;
    /// assert_eq!(VerdictKind::Stuck.name(), "stuck");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            VerdictKind::Moving => "moving",
            VerdictKind::Stuck => "stuck",
            VerdictKind::Unknown => "unknown",
        }
    }
}

/// Why a verdict is [`VerdictKind::Unknown`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnknownReason {
    /// No stored frame is `tau` seconds old yet (start-up, or just after a reset).
    NoReference,
    /// Neither frame shows a horizon or a landmark: only the ground to judge by.
    Featureless,
    /// Neither frame shows a landmark and [`DetectorParams::require_landmarks`] is set.
    NoLandmarks,
}

/// One of the three criteria of Section 2.2, in priority order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Criterion {
    /// 1: the ground mean changed by at most `alpha`.
    Ground,
    /// 2: the horizon moved by at most the row tolerance.
    Horizon,
    /// 3: the matched landmarks moved by at most the pixel tolerance and the sets agree.
    Landmarks,
}

/// The outcome of one criterion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Check {
    /// The criterion held: no change seen.
    Held,
    /// The criterion failed: a change was seen.
    Failed,
    /// Not evaluated: no reference, or nothing to compare in either frame.
    #[default]
    Skipped,
}

/// The evidence behind a [`Verdict`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Evidence {
    /// Age in seconds of the reference frame, `None` without one.
    pub reference_age: Option<f64>,
    /// Criterion 1.
    pub ground: Check,
    /// `|dA_g|`, grey levels, when criterion 1 was evaluated.
    pub ground_change: Option<f64>,
    /// Criterion 2.
    pub horizon: Check,
    /// Horizon rows moved, when both frames have a horizon.
    pub horizon_shift_rows: Option<f64>,
    /// Criterion 3.
    pub landmarks: Check,
    /// Landmarks kept from the current frame (area `>= min_landmark_area`, at most
    /// `max_landmarks`).
    pub landmarks_current: usize,
    /// Landmarks kept from the reference frame.
    pub landmarks_reference: usize,
    /// Landmark regions of the current frame (of at least `min_landmark_area` pixels) ignored
    /// as too faint ([`DetectorParams::min_landmark_contrast`]).
    pub landmarks_faint: usize,
    /// Landmark pairs matched between the two frames.
    pub landmarks_matched: usize,
    /// Median centroid motion of the matched landmarks, pixels.
    pub median_motion_px: Option<f64>,
    /// Largest centroid motion of the matched landmarks, pixels.
    pub max_motion_px: Option<f64>,
    /// Median motion of the matched landmarks on the ground plane, metres (with a camera model;
    /// measured at each landmark's foot: the bottom row of its bounding box under its centroid).
    pub median_motion_m: Option<f64>,
}

impl Evidence {
    /// The outcome of one criterion.
    pub fn check(&self, criterion: Criterion) -> Check {
        match criterion {
            Criterion::Ground => self.ground,
            Criterion::Horizon => self.horizon,
            Criterion::Landmarks => self.landmarks,
        }
    }

    /// The first criterion, in the thesis's priority order, that failed.
    pub fn first_failed(&self) -> Option<Criterion> {
        [Criterion::Ground, Criterion::Horizon, Criterion::Landmarks]
            .into_iter()
            .find(|&c| self.check(c) == Check::Failed)
    }
}

/// A verdict with its evidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The conclusion.
    pub kind: VerdictKind,
    /// Timestamp (seconds, caller's clock) of the frame judged.
    pub timestamp: f64,
    /// Which criteria held, against which reference, and the landmark motion.
    pub evidence: Evidence,
    /// Why the verdict is `Unknown`; `Some` for every `Unknown` the detector gives.
    pub unknown_reason: Option<UnknownReason>,
}

impl Verdict {
    /// A verdict without evidence (for example a scripted one, to test a controller).
    pub fn new(kind: VerdictKind, timestamp: f64) -> Self {
        Verdict {
            kind,
            timestamp,
            evidence: Evidence::default(),
            unknown_reason: None,
        }
    }
}

/// One landmark as the history keeps it (32 bytes: two to a cache line). A frame's landmarks
/// are kept in order of `centroid.0` (the matching sweeps them left to right); `rank` is the
/// landmark's place by area, which breaks the matching's ties.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct LandmarkSummary {
    centroid: (f64, f64),
    area: u64,
    /// The bottom row of its bounding box ([`BBox::y1`](crate::regions::BBox::y1)): where it
    /// meets the ground.
    bottom: u32,
    /// Its place among the frame's kept landmarks by area, largest first (ties: the earlier
    /// region first); below [`MAX_LANDMARKS_LIMIT`].
    rank: u8,
}

/// A candidate pair of landmarks: `current[cur]` and `reference[reference]` (places in the
/// x-ordered slices), `d` apart.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pair {
    d: f64,
    /// `rank` of the current landmark, times 256, plus `rank` of the reference landmark.
    ranks: u16,
    cur: u8,
    reference: u8,
}

impl Pair {
    /// The matching's order, closest first: `(d, current rank, reference rank)` as one
    /// integer. `d` is never negative (a `hypot`) nor NaN, and the bits of non-negative
    /// doubles are in their order ([`f64::total_cmp`]'s too).
    fn order(&self) -> u128 {
        (u128::from(self.d.to_bits()) << 16) | u128::from(self.ranks)
    }
}

/// One frame as the history keeps it; its timestamp and its landmarks live in flat arrays
/// beside it (the reference search reads only the timestamps).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Summary {
    mean: f64,
    count: u64,
    horizon: Option<usize>,
    landmarks: usize,
}

/// Judges frames over time: [`FrameFeatures`] in, [`Verdict`] out (see the module docs).
///
/// Allocates its history once, in [`ImmobilityDetector::new`]; [`ImmobilityDetector::update`]
/// never allocates.
#[derive(Debug, Clone)]
pub struct ImmobilityDetector {
    params: DetectorParams,
    camera: Option<CameraModel>,
    /// Ring of summaries; `slots[(head + i) % len]` for `i in 0..stored` oldest first.
    slots: Vec<Summary>,
    /// The timestamps of `slots`, slot for slot (non-decreasing oldest first).
    slot_times: Vec<f64>,
    /// `history_len * max_landmarks` landmark summaries, `max_landmarks` per slot.
    slot_landmarks: Vec<LandmarkSummary>,
    head: usize,
    stored: usize,
    /// The current frame's summary while it is judged.
    current: Summary,
    /// The current frame's timestamp.
    current_time: f64,
    /// Regions of the current frame ignored as faint.
    current_faint: usize,
    current_landmarks: Vec<LandmarkSummary>,
    /// Candidate pairs, then the pairs still open while the matching runs.
    pairs: Vec<Pair>,
    /// The matched pairs.
    matches: Vec<Pair>,
    motions_px: Vec<f64>,
    motions_m: Vec<f64>,
    last_timestamp: Option<f64>,
    last_stored: Option<f64>,
    store_interval: f64,
}

impl ImmobilityDetector {
    /// A detector with the given parameters (validated, see [`DetectorParams::validate`]).
    pub fn new(params: DetectorParams) -> Result<Self> {
        params.validate()?;
        let m = params.max_landmarks;
        let n = params.history_len;
        Ok(ImmobilityDetector {
            params,
            camera: None,
            slots: vec![Summary::default(); n],
            slot_times: vec![0.0; n],
            slot_landmarks: vec![LandmarkSummary::default(); n * m],
            head: 0,
            stored: 0,
            current: Summary::default(),
            current_time: 0.0,
            current_faint: 0,
            current_landmarks: vec![LandmarkSummary::default(); m],
            pairs: Vec::with_capacity(m * m),
            matches: Vec::with_capacity(m),
            motions_px: Vec::with_capacity(m),
            motions_m: Vec::with_capacity(m),
            last_timestamp: None,
            last_stored: None,
            store_interval: params.tau / (n - 1) as f64,
        })
    }

    /// A detector that also reports landmark motion in metres on the ground plane. The camera
    /// model must describe the frames the features come from (same size).
    pub fn with_camera(params: DetectorParams, camera: CameraModel) -> Result<Self> {
        let mut d = Self::new(params)?;
        d.camera = Some(camera);
        Ok(d)
    }

    /// The parameters.
    pub fn params(&self) -> &DetectorParams {
        &self.params
    }

    /// The camera model, if any.
    pub fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref()
    }

    /// How many frame summaries the history holds now.
    pub fn stored(&self) -> usize {
        self.stored
    }

    /// Forgets the history and the last timestamp (call it after each reconfiguration): the
    /// next verdicts are `Unknown` until a frame `tau` old is stored again, and the next
    /// timestamp may start a new time base.
    pub fn reset(&mut self) {
        self.head = 0;
        self.stored = 0;
        self.last_timestamp = None;
        self.last_stored = None;
    }

    /// Errors ([`Error::Timestamp`]) when [`ImmobilityDetector::update`] would refuse the
    /// timestamp `t`: not finite, or earlier than the last frame's.
    pub fn check_timestamp(&self, t: f64) -> Result<()> {
        if !t.is_finite() {
            return Err(Error::Timestamp {
                timestamp: t,
                reason: "timestamps must be finite",
            });
        }
        if self.last_timestamp.is_some_and(|last| t < last) {
            return Err(Error::Timestamp {
                timestamp: t,
                reason: "timestamps must not decrease (after a clock jump, or between two recordings, \
                         reset the detector first)",
            });
        }
        Ok(())
    }

    /// Judges one frame against the reference `tau` seconds earlier, then stores its summary.
    ///
    /// Errors (and leaves the detector unchanged) when the timestamp is not finite or goes
    /// backwards ([`Error::Timestamp`]), or the features are out of range ([`Error::Param`]: see
    /// [`GroundSignature::validate`]; landmark centroids must be finite).
    pub fn update(&mut self, features: &FrameFeatures<'_>) -> Result<Verdict> {
        self.check_timestamp(features.timestamp)?;
        self.update_checked(features)
    }

    /// [`ImmobilityDetector::update`] for a caller that has just passed the frame's timestamp
    /// through [`ImmobilityDetector::check_timestamp`] (the pipeline checks it first, before it
    /// filters the frame).
    pub(crate) fn update_checked(&mut self, features: &FrameFeatures<'_>) -> Result<Verdict> {
        let t = features.timestamp;
        validate_features(features)?;
        self.summarize(features);
        self.last_timestamp = Some(t);

        let verdict = match self.reference_slot(t) {
            None => Verdict {
                kind: VerdictKind::Unknown,
                timestamp: t,
                evidence: Evidence {
                    landmarks_current: self.current.landmarks,
                    landmarks_faint: self.current_faint,
                    ..Evidence::default()
                },
                unknown_reason: Some(UnknownReason::NoReference),
            },
            Some(slot) => self.judge(slot),
        };

        let due = self
            .last_stored
            .is_none_or(|last| t - last >= self.store_interval);
        if due {
            self.store_current();
            self.last_stored = Some(t);
        }
        Ok(verdict)
    }

    /// Fills `current` / `current_landmarks` with the frame's summary: the largest
    /// `max_landmarks` regions of at least `min_landmark_area` pixels and of at least
    /// `min_landmark_contrast`, ranked by area descending (ties: the earlier region first),
    /// then put in order of `centroid.0`.
    fn summarize(&mut self, features: &FrameFeatures<'_>) {
        let mut n = 0usize;
        let mut faint = 0usize;
        let cap = self.current_landmarks.len();
        let sig = features.signature;
        // Regions brighter than this are faint; no limit without a ground window.
        let faint_above = if sig.count > 0 && self.params.min_landmark_contrast > 0.0 {
            (1.0 - self.params.min_landmark_contrast) * sig.mean
        } else {
            f64::INFINITY
        };
        for region in features.landmarks {
            if region.area < self.params.min_landmark_area {
                continue;
            }
            if region.mean > faint_above {
                faint += 1;
                continue;
            }
            // Insert it after every kept landmark at least as large (stable for ties): from
            // the end, shifting the smaller ones up by one; when full, the smallest drops out.
            let kept = &mut self.current_landmarks[..cap];
            let mut k = n.min(cap - 1);
            if n == cap && kept[k].area >= region.area {
                continue;
            }
            while k > 0 && kept[k - 1].area < region.area {
                kept[k] = kept[k - 1];
                k -= 1;
            }
            kept[k] = LandmarkSummary {
                centroid: region.centroid,
                area: region.area,
                bottom: region.bbox.y1,
                rank: 0,
            };
            n = (n + 1).min(cap);
        }
        rank_and_sort_by_x(&mut self.current_landmarks[..n]);
        self.current_time = features.timestamp;
        self.current = Summary {
            mean: features.signature.mean,
            count: features.signature.count,
            horizon: features.horizon,
            landmarks: n,
        };
        self.current_faint = faint;
    }

    /// The ring slot of the newest summary at least `tau` older than `t`.
    ///
    /// The stored timestamps do not decrease oldest to newest, and `t - s >= tau` is monotone
    /// in `s` (rounding is monotone), so the summaries old enough are a prefix of the ring: a
    /// binary search finds its end in a few reads of the compact timestamp array.
    fn reference_slot(&self, t: f64) -> Option<usize> {
        let len = self.slot_times.len();
        let slot = |i: usize| {
            let s = self.head + i;
            if s >= len { s - len } else { s }
        };
        let (mut lo, mut hi) = (0, self.stored);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if t - self.slot_times[slot(mid)] >= self.params.tau {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo.checked_sub(1).map(slot)
    }

    fn store_current(&mut self) {
        let len = self.slots.len();
        let m = self.params.max_landmarks;
        let slot = if self.stored < len {
            let s = (self.head + self.stored) % len;
            self.stored += 1;
            s
        } else {
            let s = self.head;
            self.head = (self.head + 1) % len;
            s
        };
        self.slots[slot] = self.current;
        self.slot_times[slot] = self.current_time;
        let n = self.current.landmarks;
        self.slot_landmarks[slot * m..slot * m + n].copy_from_slice(&self.current_landmarks[..n]);
    }

    fn judge(&mut self, slot: usize) -> Verdict {
        let p = self.params;
        let reference = self.slots[slot];
        let current = self.current;
        let mut ev = Evidence {
            reference_age: Some(self.current_time - self.slot_times[slot]),
            landmarks_current: current.landmarks,
            landmarks_reference: reference.landmarks,
            landmarks_faint: self.current_faint,
            ..Evidence::default()
        };

        // 1. Ground mean.
        if current.count > 0 && reference.count > 0 {
            let change = (current.mean - reference.mean).abs();
            ev.ground_change = Some(change);
            ev.ground = held_if(change <= p.alpha);
        }

        // 2. Horizon.
        ev.horizon = match (current.horizon, reference.horizon) {
            (None, None) => Check::Skipped,
            (Some(a), Some(b)) => {
                let shift = a.abs_diff(b) as f64;
                ev.horizon_shift_rows = Some(shift);
                held_if(shift <= p.horizon_tolerance_rows)
            }
            _ => Check::Failed,
        };

        // 3. Landmarks.
        if current.landmarks > 0 || reference.landmarks > 0 {
            let m = p.max_landmarks;
            let ref_landmarks = &self.slot_landmarks[slot * m..slot * m + reference.landmarks];
            let cur_landmarks = &self.current_landmarks[..current.landmarks];
            let matched = match_landmarks(
                cur_landmarks,
                ref_landmarks,
                &p,
                &mut self.pairs,
                &mut self.matches,
            );
            self.motions_px.clear();
            self.motions_m.clear();
            for pair in &self.matches {
                self.motions_px.push(pair.d);
                if let (Some(cam), Some(a), Some(b)) = (
                    self.camera.as_ref(),
                    cur_landmarks.get(usize::from(pair.cur)),
                    ref_landmarks.get(usize::from(pair.reference)),
                ) && let Some(m) = cam.ground_distance(foot(a), foot(b))
                {
                    self.motions_m.push(m);
                }
            }
            let unmatched = current.landmarks + reference.landmarks - 2 * matched;
            ev.landmarks_matched = matched;
            ev.max_motion_px = self.motions_px.iter().copied().reduce(f64::max);
            ev.median_motion_px = median(&mut self.motions_px);
            ev.median_motion_m = median(&mut self.motions_m);
            let still = ev
                .max_motion_px
                .is_some_and(|d| d <= p.landmark_tolerance_px);
            ev.landmarks = held_if(matched > 0 && unmatched <= p.max_unmatched_landmarks && still);
        }

        let (kind, unknown_reason) = if ev.first_failed().is_some() {
            (VerdictKind::Moving, None)
        } else if ev.horizon == Check::Skipped && ev.landmarks == Check::Skipped {
            (VerdictKind::Unknown, Some(UnknownReason::Featureless))
        } else if p.require_landmarks && ev.landmarks == Check::Skipped {
            (VerdictKind::Unknown, Some(UnknownReason::NoLandmarks))
        } else {
            (VerdictKind::Stuck, None)
        };
        Verdict {
            kind,
            timestamp: self.current_time,
            evidence: ev,
            unknown_reason,
        }
    }
}

fn held_if(ok: bool) -> Check {
    if ok { Check::Held } else { Check::Failed }
}

fn validate_features(features: &FrameFeatures<'_>) -> Result<()> {
    features.signature.validate()?;
    for region in features.landmarks {
        let (x, y) = region.centroid;
        if !(x.is_finite() && y.is_finite()) {
            return Err(Error::param(
                "landmarks.centroid",
                format_args!("({x}, {y})"),
                "landmark centroids must be finite",
            ));
        }
    }
    Ok(())
}

/// Greedy one-to-one matching, closest pair first, among pairs within the match radius and of
/// similar area. `current` and `reference` are a frame's kept landmarks in order of
/// `centroid.0` ([`rank_and_sort_by_x`]). Fills `matches` with the matched pairs (in no
/// particular order) and returns how many there are.
///
/// Closest first means in the order of `(distance, current rank, reference rank)`
/// ([`Pair::order`]), a total order (no two pairs share both ranks). The greedy pass over the
/// sorted pairs accepts a pair when neither of its landmarks is taken yet. The same pairs,
/// without sorting and without looking at every pair of landmarks:
///
/// - **Candidates**: a sweep over both x-ordered sides sees only the pairs with
///   `|dx| <= match_radius_px` (and a hair), the bound the old all-pairs loop tested first.
///   `dx = a.x - b.x` as computed is monotone in each coordinate (rounding is monotone), so for
///   each current landmark those references are a run of the reference order, and the run's
///   start only moves right as the current landmarks do.
/// - **Selection** in rounds: a pair that is the least of the open pairs at both its landmarks
///   comes before every other open pair at either landmark, so the greedy pass finds both
///   landmarks free when it gets there and accepts it; taking it closes only pairs that the
///   pass would refuse. Each round accepts every such pair (at least the least open pair, and
///   no two share a landmark), then drops the pairs with a taken landmark. A frozen scene,
///   where each landmark has one candidate, takes one round.
fn match_landmarks(
    current: &[LandmarkSummary],
    reference: &[LandmarkSummary],
    p: &DetectorParams,
    pairs: &mut Vec<Pair>,
    matches: &mut Vec<Pair>,
) -> usize {
    pairs.clear();
    matches.clear();
    // A pair with `|dx|` or `|dy|` above this has `hypot(dx, dy) >= max(|dx|, |dy|)` (to within
    // hypot's error, under 1e-15 relative) `> match_radius_px`: it is skipped without `hypot`,
    // as the radius test would skip it.
    let box_half = p.match_radius_px * (1.0 + 1e-12);
    let mut first = 0;
    for (i, a) in current.iter().enumerate() {
        // References left of the box of `a` are left of every later (not smaller) `a.x`'s.
        while let Some(b) = reference.get(first)
            && a.centroid.0 - b.centroid.0 > box_half
        {
            first += 1;
        }
        for (j, b) in reference.iter().enumerate().skip(first) {
            let dx = a.centroid.0 - b.centroid.0;
            if dx < -box_half {
                // So are the references after `b`.
                break;
            }
            let dy = a.centroid.1 - b.centroid.1;
            if dy.abs() > box_half {
                continue;
            }
            let (small, large) = (a.area.min(b.area), a.area.max(b.area));
            // Both areas are >= 1 unless min_landmark_area is 0; a 0/0 pair is similar.
            let ratio = if large == 0 {
                1.0
            } else {
                small as f64 / large as f64
            };
            if ratio < p.min_area_ratio {
                continue;
            }
            let d = dx.hypot(dy);
            if d <= p.match_radius_px {
                // Places and ranks fit in u8: max_landmarks <= 64.
                pairs.push(Pair {
                    d,
                    ranks: u16::from(a.rank) << 8 | u16::from(b.rank),
                    cur: i as u8,
                    reference: j as u8,
                });
            }
        }
    }
    // The least open pair at each landmark, by place; `u128::MAX` is no pair's order.
    let mut least_cur = [u128::MAX; MAX_LANDMARKS_LIMIT];
    let mut least_ref = [u128::MAX; MAX_LANDMARKS_LIMIT];
    let (mut used_cur, mut used_ref) = (0u64, 0u64);
    while !pairs.is_empty() {
        let (cur_least, ref_least) = (
            &mut least_cur[..current.len()],
            &mut least_ref[..reference.len()],
        );
        cur_least.fill(u128::MAX);
        ref_least.fill(u128::MAX);
        for pair in pairs.iter() {
            let order = pair.order();
            if let Some(least) = cur_least.get_mut(usize::from(pair.cur)) {
                *least = (*least).min(order);
            }
            if let Some(least) = ref_least.get_mut(usize::from(pair.reference)) {
                *least = (*least).min(order);
            }
        }
        for pair in pairs.iter() {
            let order = pair.order();
            if cur_least.get(usize::from(pair.cur)) == Some(&order)
                && ref_least.get(usize::from(pair.reference)) == Some(&order)
            {
                used_cur |= 1u64 << pair.cur;
                used_ref |= 1u64 << pair.reference;
                matches.push(*pair);
            }
        }
        pairs.retain(|pair| {
            used_cur & (1u64 << pair.cur) == 0 && used_ref & (1u64 << pair.reference) == 0
        });
    }
    matches.len()
}

/// Sets each landmark's `rank` to its place in `landmarks` (in area order), then sorts them by
/// `centroid.0` (insertion sort: at most 64 of them; the order of equal `x` does not matter).
fn rank_and_sort_by_x(landmarks: &mut [LandmarkSummary]) {
    for (rank, l) in landmarks.iter_mut().enumerate() {
        // At most MAX_LANDMARKS_LIMIT landmarks.
        l.rank = rank as u8;
    }
    for k in 1..landmarks.len() {
        let item = landmarks[k];
        let mut j = k;
        while j > 0 && landmarks[j - 1].centroid.0 > item.centroid.0 {
            landmarks[j] = landmarks[j - 1];
            j -= 1;
        }
        landmarks[j] = item;
    }
}

/// Where a landmark meets the ground: the bottom row of its box, under its centroid.
fn foot(l: &LandmarkSummary) -> (f64, f64) {
    (l.centroid.0, f64::from(l.bottom))
}

/// Sorts by [`f64::total_cmp`] (insertion sort: at most 64 values here, and a few lines of code
/// where the library's sort brings kilobytes). Values equal under `total_cmp` have the same
/// bits, so the result is the library sort's.
fn sort_small(values: &mut [f64]) {
    for k in 1..values.len() {
        let mut j = k;
        while j > 0 && values[j - 1].total_cmp(&values[j]) == Ordering::Greater {
            values.swap(j - 1, j);
            j -= 1;
        }
    }
}

/// The median (mean of the two middle values for an even count); sorts `values` in place.
fn median(values: &mut [f64]) -> Option<f64> {
    sort_small(values);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => values.get(n / 2).copied(),
        _ => Some((values.get(n / 2 - 1)? + values.get(n / 2)?) / 2.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift64*), so the tests need no dependency.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
    }

    /// The matching as it was (the reference): every pair of landmarks in area order through
    /// `hypot`, a library sort, one greedy pass.
    fn match_reference(
        current: &[LandmarkSummary],
        reference: &[LandmarkSummary],
        p: &DetectorParams,
    ) -> Vec<(f64, u8, u8)> {
        let mut pairs = Vec::new();
        for (i, a) in current.iter().enumerate() {
            for (j, b) in reference.iter().enumerate() {
                let (small, large) = (a.area.min(b.area), a.area.max(b.area));
                let ratio = if large == 0 {
                    1.0
                } else {
                    small as f64 / large as f64
                };
                if ratio < p.min_area_ratio {
                    continue;
                }
                let d = (a.centroid.0 - b.centroid.0).hypot(a.centroid.1 - b.centroid.1);
                if d <= p.match_radius_px {
                    pairs.push((d, i as u8, j as u8));
                }
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
        let (mut used_cur, mut used_ref) = (0u64, 0u64);
        let mut accepted = Vec::new();
        for (d, i, j) in pairs {
            if used_cur & (1 << i) != 0 || used_ref & (1 << j) != 0 {
                continue;
            }
            used_cur |= 1 << i;
            used_ref |= 1 << j;
            accepted.push((d, i, j));
        }
        accepted
    }

    /// The new matching on landmarks in area order (place = rank), as the detector runs it
    /// (ranked and put in x order first): the matched pairs as `(distance, current rank,
    /// reference rank)`, in the sorted greedy pass's order.
    fn match_swept(
        current: &[LandmarkSummary],
        reference: &[LandmarkSummary],
        p: &DetectorParams,
    ) -> Vec<(f64, u8, u8)> {
        let (mut cur, mut refs) = (current.to_vec(), reference.to_vec());
        rank_and_sort_by_x(&mut cur);
        rank_and_sort_by_x(&mut refs);
        for side in [&cur, &refs] {
            assert!(side.windows(2).all(|w| w[0].centroid.0 <= w[1].centroid.0));
        }
        let (mut pairs, mut matches) = (Vec::new(), Vec::new());
        let n = match_landmarks(&cur, &refs, p, &mut pairs, &mut matches);
        assert_eq!(n, matches.len());
        let mut got: Vec<(f64, u8, u8)> = matches
            .iter()
            .map(|m| {
                let (i, j) = ((m.ranks >> 8) as u8, m.ranks as u8);
                // The places name the landmarks of those ranks, at that distance.
                let (a, b) = (cur[usize::from(m.cur)], refs[usize::from(m.reference)]);
                assert_eq!((a.rank, b.rank), (i, j));
                assert_eq!(a, current[usize::from(i)]);
                assert_eq!(b, reference[usize::from(j)]);
                let d = (a.centroid.0 - b.centroid.0).hypot(a.centroid.1 - b.centroid.1);
                assert_eq!(d.to_bits(), m.d.to_bits());
                (m.d, i, j)
            })
            .collect();
        got.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
        got
    }

    /// `(distance bits, current index, reference index)`: pairs compared bit for bit.
    fn bits(pairs: &[(f64, u8, u8)]) -> Vec<(u64, u8, u8)> {
        pairs.iter().map(|&(d, i, j)| (d.to_bits(), i, j)).collect()
    }

    /// Landmarks in area order with `rank` set as the detector sets it.
    fn ranked(mut landmarks: Vec<LandmarkSummary>) -> Vec<LandmarkSummary> {
        for (rank, l) in landmarks.iter_mut().enumerate() {
            l.rank = rank as u8;
        }
        landmarks
    }

    /// Landmarks on a grid of quarter pixels in a small field, so that distances tie exactly
    /// (3-4-5 triangles, mirrored offsets) and land exactly on the match radius.
    fn landmarks(rng: &mut Rng, n: usize) -> Vec<LandmarkSummary> {
        (0..n)
            .map(|_| LandmarkSummary {
                centroid: (rng.below(160) as f64 * 0.25, rng.below(120) as f64 * 0.25),
                area: 10 + rng.below(30),
                bottom: rng.below(150) as u32,
                rank: 0,
            })
            .collect()
    }

    /// A coordinate for the layout `kind`: 0, a quarter-pixel grid (ties); 1, five values 6 px
    /// apart (equal `x`, pairs on the radius); 2, any double in a field a little larger than
    /// `span` (negative ones, zeros of both signs); 3, huge values whose differences overflow.
    fn coordinate(rng: &mut Rng, kind: u64, span: u64) -> f64 {
        match kind {
            0 => rng.below(span * 4) as f64 * 0.25,
            1 => (rng.below(5) * 6) as f64,
            2 => match rng.below(8) {
                0 => 0.0,
                1 => -0.0,
                _ => (rng.next() >> 11) as f64 / (1u64 << 53) as f64 * (span as f64 + 40.0) - 20.0,
            },
            _ => [f64::MAX, -f64::MAX, 1e308, -1e308, 0.0, 1.0][rng.below(6) as usize],
        }
    }

    /// A landmark set of the layout `kind` (see [`coordinate`]); areas sometimes 0 to 2 (a
    /// `min_landmark_area` of 0), often equal.
    fn layout(rng: &mut Rng, n: usize, kind: u64) -> Vec<LandmarkSummary> {
        let small_areas = rng.below(8) == 0;
        (0..n)
            .map(|_| LandmarkSummary {
                centroid: (coordinate(rng, kind, 40), coordinate(rng, kind, 30)),
                area: if small_areas {
                    rng.below(3)
                } else {
                    10 + rng.below(30)
                },
                bottom: rng.below(150) as u32,
                rank: 0,
            })
            .collect()
    }

    /// The reference frame of a scene that barely moved: each landmark of `current` moved by
    /// up to a pixel in quarters (or not at all), grown by up to 2 pixels, a few dropped, a
    /// few new ones, shuffled.
    fn moved(rng: &mut Rng, current: &[LandmarkSummary]) -> Vec<LandmarkSummary> {
        let step = |rng: &mut Rng| (rng.below(9) as f64 - 4.0) * 0.25;
        let mut out = Vec::new();
        for l in current {
            if rng.below(8) != 0 {
                out.push(LandmarkSummary {
                    centroid: (l.centroid.0 + step(rng), l.centroid.1 + step(rng)),
                    area: l.area + rng.below(3),
                    ..*l
                });
            }
        }
        let extra = rng.below(3) as usize;
        out.extend(layout(rng, extra, 0));
        for k in (1..out.len()).rev() {
            out.swap(k, rng.below(k as u64 + 1) as usize);
        }
        out.truncate(MAX_LANDMARKS_LIMIT);
        out
    }

    /// How many landmarks one side has: none, up to 16, exactly 16, or 17 to 64.
    fn side_count(rng: &mut Rng) -> usize {
        match rng.below(10) {
            0 => 0,
            1..=6 => rng.below(17) as usize,
            7 => 16,
            _ => 17 + rng.below(48) as usize,
        }
    }

    #[test]
    fn swept_matching_equals_sorted_greedy_matching() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut matched, mut large, mut empty_sides, mut on_radius) = (0, 0, 0, 0);
        for round in 0..6000 {
            let kind = rng.below(5);
            let n_cur = side_count(&mut rng);
            let cur = ranked(if kind == 4 {
                landmarks(&mut rng, n_cur)
            } else {
                layout(&mut rng, n_cur, kind)
            });
            let reference = ranked(if rng.below(2) == 0 {
                moved(&mut rng, &cur)
            } else {
                let n_ref = side_count(&mut rng);
                layout(&mut rng, n_ref, kind.min(3))
            });
            let p = DetectorParams {
                match_radius_px: [12.0, 5.0, 1.0, 0.25, 40.0, 6.0, 1e-3][round % 7],
                min_area_ratio: [0.5, 0.0, 0.9, 1.0][round % 4],
                ..DetectorParams::default()
            };
            let expected = match_reference(&cur, &reference, &p);
            let got = match_swept(&cur, &reference, &p);
            assert_eq!(bits(&got), bits(&expected), "round {round}");
            matched += got.len();
            large += usize::from(cur.len() > 16 && reference.len() > 16);
            empty_sides += usize::from(cur.is_empty() || reference.is_empty());
            on_radius += got.iter().filter(|m| m.0 == p.match_radius_px).count();
        }
        // The inputs exercise what they are meant to.
        assert!(matched > 20_000, "{matched}");
        assert!(large > 150, "{large}");
        assert!(empty_sides > 300, "{empty_sides}");
        assert!(on_radius > 100, "{on_radius}");
    }

    #[test]
    fn swept_matching_picks_ties_by_rank() {
        // Both current landmarks are 5 px from both reference landmarks: the pairs tie on the
        // distance and go by (current, reference) rank, whatever their x order.
        let at = |x, y| LandmarkSummary {
            centroid: (x, y),
            area: 20,
            bottom: 0,
            rank: 0,
        };
        let p = DetectorParams::default();
        for (cur, reference) in [
            ([at(0.0, 0.0), at(6.0, 8.0)], [at(3.0, 4.0), at(3.0, 4.0)]),
            ([at(6.0, 8.0), at(0.0, 0.0)], [at(3.0, 4.0), at(3.0, 4.0)]),
        ] {
            let (cur, reference) = (ranked(cur.to_vec()), ranked(reference.to_vec()));
            let expected = [(5.0, 0, 0), (5.0, 1, 1)];
            assert_eq!(match_reference(&cur, &reference, &p), expected);
            assert_eq!(match_swept(&cur, &reference, &p), expected);
        }
        // A chain: current k, reference k, current k + 1, ... on a line, each gap a quarter
        // pixel wider than the one before: each pair is nearer than the next one along, so
        // the rounds accept one pair at a time, from the left.
        let (mut cur, mut reference, mut x) = (Vec::new(), Vec::new(), 0.0);
        for k in 0..8 {
            cur.push(at(x, 0.0));
            x += 3.0 + 0.5 * k as f64;
            reference.push(at(x, 0.0));
            x += 3.25 + 0.5 * k as f64;
        }
        let (cur, reference) = (ranked(cur), ranked(reference));
        let expected = match_reference(&cur, &reference, &p);
        assert_eq!(expected.len(), 8);
        assert_eq!(bits(&match_swept(&cur, &reference, &p)), bits(&expected));
        // Exactly on the radius (12 px), along either axis, either side first.
        let edge = ranked(vec![at(12.0, 0.0), at(-12.0, 0.0), at(0.0, -12.0)]);
        let origin = ranked(vec![at(0.0, 0.0)]);
        assert_eq!(match_swept(&edge, &origin, &p), [(12.0, 0, 0)]);
        assert_eq!(match_swept(&origin, &edge, &p), [(12.0, 0, 0)]);
        assert_eq!(match_swept(&edge, &[], &p), []);
        assert_eq!(match_swept(&[], &edge, &p), []);
    }

    #[test]
    fn summaries_keep_the_largest_ranked_and_in_x_order() {
        let mut rng = Rng(4242);
        for round in 0..500 {
            let params = DetectorParams {
                max_landmarks: [16, 1, 5, 64][round % 4],
                ..DetectorParams::default()
            };
            let mut d = ImmobilityDetector::new(params).unwrap();
            let n = rng.below(80) as usize;
            let regions: Vec<Region> = (0..n)
                .map(|_| Region {
                    area: 5 + rng.below(20),
                    bbox: crate::regions::BBox {
                        x0: 0,
                        y0: 0,
                        x1: 1,
                        y1: rng.below(150) as u32,
                    },
                    centroid: (rng.below(800) as f64 * 0.25, rng.below(600) as f64 * 0.25),
                    mean: [40.0, 95.0][rng.below(2) as usize],
                })
                .collect();
            let signature = GroundSignature {
                mean: 120.0,
                std: 1.0,
                count: 10,
            };
            d.summarize(&FrameFeatures {
                timestamp: 0.0,
                signature,
                horizon: None,
                landmarks: &regions,
            });
            // The largest regions not too small nor faint, ties in region order (stable sort).
            let mut expected: Vec<&Region> = regions
                .iter()
                .filter(|r| r.area >= params.min_landmark_area && r.mean <= 0.75 * 120.0)
                .collect();
            expected.sort_by_key(|r| std::cmp::Reverse(r.area));
            expected.truncate(params.max_landmarks);
            let kept = &d.current_landmarks[..d.current.landmarks];
            assert_eq!(kept.len(), expected.len());
            assert!(kept.windows(2).all(|w| w[0].centroid.0 <= w[1].centroid.0));
            let mut by_rank = kept.to_vec();
            by_rank.sort_by_key(|l| l.rank);
            for (rank, (l, r)) in by_rank.iter().zip(&expected).enumerate() {
                assert_eq!(usize::from(l.rank), rank);
                assert_eq!(
                    (l.centroid, l.area, l.bottom),
                    (r.centroid, r.area, r.bbox.y1)
                );
            }
        }
    }

    #[test]
    fn insertion_sort_equals_library_sort() {
        let mut rng = Rng(12345);
        let specials = [0.0, -0.0, 1.0, -1.0, f64::INFINITY, 0.5, 2.5];
        for _ in 0..2000 {
            let n = rng.below(65) as usize;
            let values: Vec<f64> = (0..n)
                .map(|_| match rng.below(3) {
                    0 => specials[rng.below(specials.len() as u64) as usize],
                    1 => rng.below(8) as f64 * 0.5,
                    _ => f64::from_bits(0x3ff0_0000_0000_0000 | (rng.next() >> 12)),
                })
                .collect();
            let mut expected = values.clone();
            expected.sort_by(f64::total_cmp);
            let mut got = values;
            sort_small(&mut got);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&expected));
        }
        assert_eq!(median(&mut [3.0, 1.0, 2.0, 10.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }

    #[test]
    fn binary_reference_search_equals_the_newest_first_scan() {
        let mut rng = Rng(777);
        for round in 0..300 {
            let params = DetectorParams {
                tau: [5.0, 0.3, 1.0][round % 3],
                history_len: [2, 3, 8, 64][round % 4],
                ..DetectorParams::default()
            };
            let mut d = ImmobilityDetector::new(params).unwrap();
            let mut t = 0.0;
            for _ in 0..200 {
                // Steps of 0 to 0.3 s in quarters of 0.1, so timestamps repeat and ages land
                // exactly on tau.
                t += rng.below(4) as f64 * 0.1;
                if rng.below(50) == 0 {
                    d.reset();
                }
                let len = d.slots.len();
                let expected = (0..d.stored)
                    .rev()
                    .map(|i| (d.head + i) % len)
                    .find(|&slot| t - d.slot_times[slot] >= params.tau);
                assert_eq!(d.reference_slot(t), expected);
                let features = FrameFeatures {
                    timestamp: t,
                    signature: GroundSignature {
                        mean: 100.0,
                        std: 1.0,
                        count: 10,
                    },
                    horizon: Some(10),
                    landmarks: &[],
                };
                d.update(&features).unwrap();
            }
        }
    }
}
