//! The whole per-frame pipeline in one call, reusing its buffers: ground signature, horizon,
//! landmark mask, landmark regions and the immobility verdict.
//!
//! [`Pipeline::process`] does not run the stage kernels one after the other: after the ground
//! signature it makes one bottom-up pass that stops at the horizon, counting the horizon
//! criterion and finding the landmark runs from one read of each row (SIMD bitmasks with
//! runtime CPU dispatch, [`crate::simd`]), then labels the runs by union-find with statistics
//! per provisional label. The landmark mask is never written during a frame: [`Pipeline::landmark_mask`]
//! paints it from the runs the first time it is asked for. The results equal the kernels'
//! exactly (the tests check it on every dispatch level).

use crate::camera::CameraModel;
use crate::denoise::{Denoise, DenoiseParams, FrameAverage, denoise_dispatch};
use crate::error::Result;
use crate::frame::{GrayImage, GrayView, LabelImage};
use crate::fused::{ground_signature_walking, scan_ground};
use crate::ground::{GroundParams, GroundSignature, ground_signature_with};
use crate::horizon::{Horizon, HorizonParams};
use crate::landmarks::{LANDMARK, LandmarkParams, landmark_display_with};
use crate::motion::{
    Check, DetectorParams, FrameFeatures, ImmobilityDetector, UnknownReason, Verdict, VerdictKind,
};
use crate::regions::{Region, RegionParams, RegionScratch, label_runs};
use crate::simd::{Dispatch, Kernels};
use std::sync::{Mutex, OnceLock};

/// Parameters of every stage; `Default` is the thesis's values throughout (no denoising).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineParams {
    /// The ground window (Eq. 2-3).
    pub ground: GroundParams,
    /// The horizon search (Figure 7: `mu1`, `mu2`, the criterion).
    pub horizon: HorizonParams,
    /// Landmark detection (`mu2`; the same symbol and default as the horizon's, kept apart so
    /// each can be tuned).
    pub landmarks: LandmarkParams,
    /// Labelling of the landmark mask (`min_area`; `beta` is not used on a two-level mask).
    pub regions: RegionParams,
    /// The immobility detector (`tau`, `alpha`, tolerances).
    pub detector: DetectorParams,
    /// A camera model, to report landmark motion in metres as well as pixels.
    pub camera: Option<CameraModel>,
    /// Denoising of noisy frames before the pixel tests: on a frame whose raw ground window is
    /// noisy ([`DenoiseParams::filter_for`]), the filtered frame gives the signature, the
    /// horizon, the landmarks, the regions' grey means and the display image. Default:
    /// [`DenoiseParams::off`] (the thesis); [`DenoiseParams::default`] is the rule measured on
    /// the twin (a 3x3 box on its 5 % light frames, never on 50 % and 100 %). With
    /// [`DenoiseParams::temporal_frames`] above 1 the filtered frame is then averaged with
    /// the filtered frames before it (a [`FrameAverage`]) before it feeds those stages.
    pub denoise: DenoiseParams,
    /// Keep the thesis's display image (Figure 8d) of each frame: one more pass per frame.
    pub display_image: bool,
    /// Keep a label image of the landmark regions: one more pass per frame.
    pub label_image: bool,
}

impl Default for PipelineParams {
    fn default() -> Self {
        PipelineParams {
            ground: GroundParams::default(),
            horizon: HorizonParams::default(),
            landmarks: LandmarkParams::default(),
            regions: RegionParams::default(),
            detector: DetectorParams::default(),
            camera: None,
            denoise: DenoiseParams::off(),
            display_image: false,
            label_image: false,
        }
    }
}

/// What [`Pipeline::process`] found in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameReport {
    /// The frame's timestamp, seconds on the caller's clock.
    pub timestamp: f64,
    /// The ground signature `A_g`, `s_g`.
    pub signature: GroundSignature,
    /// The horizon, `None` when only ground is in view.
    pub horizon: Option<Horizon>,
    /// Number of landmark pixels below the horizon.
    pub landmark_pixels: usize,
    /// The 8-connected landmark regions, in raster order of their first pixel; region `i` has
    /// label `i + 1` in [`Pipeline::label_image`].
    pub regions: Vec<Region>,
    /// The detector's verdict on this frame.
    pub verdict: Verdict,
}

/// The per-frame pipeline: call [`Pipeline::process`] once per frame.
///
/// Buffers are sized by the first frame (and again whenever the frame size grows); after that,
/// processing a frame allocates nothing.
#[derive(Debug)]
pub struct Pipeline {
    params: PipelineParams,
    detector: ImmobilityDetector,
    dispatch: Dispatch,
    /// The last frame's landmark mask, painted from the runs on first request.
    mask: OnceLock<Option<GrayImage>>,
    /// The previous frame's mask buffer, for the next mask to reuse.
    spare_mask: Mutex<Option<GrayImage>>,
    /// The size of the last frame.
    size: (usize, usize),
    display: Option<GrayImage>,
    labels: Option<LabelImage>,
    /// A label buffer given back by [`Pipeline::give_label_buffer`], for the next label image.
    spare_labels: Option<LabelImage>,
    /// The filtered frame, when the last frame was denoised.
    denoised: Option<GrayImage>,
    /// The moving average of the consecutive filtered frames
    /// ([`DenoiseParams::temporal_frames`]).
    average: FrameAverage,
    scratch: RegionScratch,
    report: FrameReport,
    valid: bool,
}

impl Clone for Pipeline {
    fn clone(&self) -> Self {
        Pipeline {
            params: self.params,
            detector: self.detector.clone(),
            dispatch: self.dispatch,
            mask: self.mask.clone(),
            spare_mask: Mutex::new(None),
            size: self.size,
            display: self.display.clone(),
            labels: self.labels.clone(),
            spare_labels: None,
            denoised: self.denoised.clone(),
            average: self.average.clone(),
            scratch: self.scratch.clone(),
            report: self.report.clone(),
            valid: self.valid,
        }
    }
}

impl Pipeline {
    /// A pipeline with `params`, every stage's parameters validated.
    pub fn new(params: PipelineParams) -> Result<Pipeline> {
        params.ground.validate()?;
        params.horizon.validate()?;
        params.landmarks.validate()?;
        params.denoise.validate()?;
        let detector = match params.camera {
            Some(camera) => ImmobilityDetector::with_camera(params.detector, camera)?,
            None => ImmobilityDetector::new(params.detector)?,
        };
        Ok(Pipeline {
            params,
            detector,
            dispatch: Dispatch::Auto,
            mask: OnceLock::new(),
            spare_mask: Mutex::new(None),
            size: (0, 0),
            display: None,
            labels: None,
            spare_labels: None,
            denoised: None,
            average: FrameAverage::new(),
            scratch: RegionScratch::default(),
            report: FrameReport {
                timestamp: 0.0,
                signature: GroundSignature::default(),
                horizon: None,
                landmark_pixels: 0,
                regions: Vec::new(),
                verdict: Verdict::new(VerdictKind::Unknown, 0.0),
            },
            valid: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PipelineParams {
        &self.params
    }

    /// The row-kernel level the pipeline asks for ([`Dispatch::Auto`] unless
    /// [`Pipeline::set_dispatch`] chose one).
    pub fn dispatch(&self) -> Dispatch {
        self.dispatch
    }

    /// Runs the pipeline's row kernels at `dispatch` (for example [`Dispatch::Scalar`] to rule
    /// out the intrinsics); every level gives the same reports. Errors, keeping the old level,
    /// when the CPU cannot run it.
    pub fn set_dispatch(&mut self, dispatch: Dispatch) -> Result<()> {
        dispatch.resolve()?;
        self.dispatch = dispatch;
        self.scratch.set_dispatch(dispatch)
    }

    /// The immobility detector.
    pub fn detector(&self) -> &ImmobilityDetector {
        &self.detector
    }

    /// Forgets the detector's history (after a reconfiguration): verdicts are `Unknown` until a
    /// frame `tau` old exists again. The temporal average of denoised frames
    /// ([`DenoiseParams::temporal_frames`]) starts again too.
    pub fn reset_detector(&mut self) {
        self.detector.reset();
        self.average.reset();
    }

    /// Processes one frame taken at `timestamp` (seconds, the caller's clock: finite and
    /// non-decreasing) and returns its report.
    ///
    /// On an error the frame is dropped: the detector is unchanged, and [`Pipeline::report`]
    /// and the image getters return `None` until the next successful frame.
    pub fn process(&mut self, view: GrayView<'_>, timestamp: f64) -> Result<&FrameReport> {
        self.valid = false;
        if let Some(Some(mask)) = self.mask.take() {
            *self.spare_mask.get_mut().unwrap_or_else(|e| e.into_inner()) = Some(mask);
        }
        // A frame the detector would refuse is dropped before any work (or the average) sees it.
        self.detector.check_timestamp(timestamp)?;
        let (w, h) = (view.width(), view.height());
        let kernels = Kernels::new(self.dispatch)?;
        let p = &self.params;
        // The signature asks for the frame's page translations ahead, before the signature and
        // the scan meet them one page at a time (a frame from memory has lost them:
        // `fused.rs`).
        let mut signature = ground_signature_walking(view, &p.ground, kernels)?;
        let filter = p.denoise.filter_for(view, &signature, &p.ground)?;
        if p.denoise.filter != Denoise::Off {
            // Sized by the first frame, so that the first noisy frame allocates nothing.
            match &mut self.denoised {
                Some(buf) => buf.resize(w, h)?,
                None => self.denoised = Some(GrayImage::new(w, h)?),
            }
        }
        let view = match &mut self.denoised {
            Some(buf) if filter != Denoise::Off => {
                denoise_dispatch(view, buf, filter, self.dispatch)?;
                signature = ground_signature_with(buf.view(), &p.ground, kernels)?;
                if p.denoise.temporal_frames > 1 {
                    // The signature is the filtered frames' averaged, not the average's own.
                    signature = self.average.smooth_dispatch(
                        buf,
                        &signature,
                        p.denoise.temporal_frames,
                        self.dispatch,
                    )?;
                }
                buf.view()
            }
            _ => {
                // An unfiltered frame ends the run of filtered ones the average spans.
                self.average.reset();
                view
            }
        };
        let horizon_test = p.horizon.pixel_test(&signature)?;
        let min_count = p.horizon.min_count(w)?;
        let test = p.landmarks.pixel_test(&signature)?;
        let (horizon, landmark_pixels) = scan_ground(
            view,
            kernels,
            &horizon_test,
            min_count,
            &test,
            &mut self.scratch,
        );
        let horizon_row = horizon.map(|h| h.row);
        if p.display_image {
            if self.display.is_none() {
                self.display = Some(GrayImage::new(w, h)?);
            }
            if let Some(display) = &mut self.display {
                display.resize(w, h)?;
                landmark_display_with(view, &test, &signature, horizon_row, display)?;
            }
        }
        if p.label_image && self.labels.is_none() {
            self.labels = Some(match self.spare_labels.take() {
                Some(spare) => spare,
                None => LabelImage::new(w, h)?,
            });
        }
        let labels = match &mut self.labels {
            Some(labels) if p.label_image => {
                labels.resize(w, h)?;
                Some(labels)
            }
            _ => None,
        };
        label_runs(
            &mut self.scratch,
            p.regions.min_area,
            &mut self.report.regions,
            labels,
        );
        self.size = (w, h);
        let mut verdict = self.detector.update_checked(&FrameFeatures {
            timestamp,
            signature,
            horizon: horizon_row,
            landmarks: &self.report.regions,
        })?;
        // In dim light the horizon is where the rover's own light fades: no evidence.
        if filter != Denoise::Off
            && p.denoise.require_landmarks
            && verdict.kind == VerdictKind::Stuck
            && verdict.evidence.landmarks == Check::Skipped
        {
            verdict.kind = VerdictKind::Unknown;
            verdict.unknown_reason = Some(UnknownReason::NoLandmarks);
        }
        let r = &mut self.report;
        r.timestamp = timestamp;
        r.signature = signature;
        r.horizon = horizon;
        r.landmark_pixels = landmark_pixels;
        r.verdict = verdict;
        self.valid = true;
        Ok(&self.report)
    }

    /// The report of the last frame processed without error.
    pub fn report(&self) -> Option<&FrameReport> {
        self.valid.then_some(&self.report)
    }

    /// The landmark mask (255 landmark, 0 not) of the last frame, painted from its landmark
    /// runs on the first call after the frame (it reuses the previous mask's buffer).
    pub fn landmark_mask(&self) -> Option<&GrayImage> {
        if !self.valid {
            return None;
        }
        self.mask
            .get_or_init(|| {
                let (w, h) = self.size;
                let spare = self
                    .spare_mask
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .take();
                // The size came from a valid frame, so it is valid for an image too.
                let mut mask = match spare {
                    Some(mut m) => {
                        m.resize(w, h).ok()?;
                        m
                    }
                    None => GrayImage::new(w, h).ok()?,
                };
                let raw = mask.as_raw_mut();
                raw.fill(0);
                for run in &self.scratch.runs {
                    let start = run.y as usize * w;
                    if let Some(px) = raw.get_mut(start + run.x0 as usize..start + run.x1 as usize)
                    {
                        px.fill(LANDMARK);
                    }
                }
                Some(mask)
            })
            .as_ref()
    }

    /// The display image (Figure 8d) of the last frame, when
    /// [`PipelineParams::display_image`] asks for it.
    pub fn display_image(&self) -> Option<&GrayImage> {
        self.display.as_ref().filter(|_| self.valid)
    }

    /// The label image of the last frame's regions, when [`PipelineParams::label_image`] asks
    /// for it.
    pub fn label_image(&self) -> Option<&LabelImage> {
        self.labels.as_ref().filter(|_| self.valid)
    }

    /// Moves the last frame's label image out of the pipeline, without a copy (`None` when
    /// [`Pipeline::label_image`] is `None`). Afterwards [`Pipeline::label_image`] is `None`
    /// until the next frame, which paints its labels into a new buffer, or into one given with
    /// [`Pipeline::give_label_buffer`] (so that handing every frame's labels over allocates
    /// nothing once two buffers take turns).
    pub fn take_label_image(&mut self) -> Option<LabelImage> {
        if self.valid { self.labels.take() } else { None }
    }

    /// Gives the pipeline `buffer` (any size, any contents: it is resized and every label
    /// repainted) to paint its next label image into instead of allocating one. Returns it
    /// back when the pipeline does not need it (it has a buffer already, or keeps no label
    /// image).
    pub fn give_label_buffer(&mut self, buffer: LabelImage) -> Option<LabelImage> {
        if self.params.label_image && self.labels.is_none() && self.spare_labels.is_none() {
            self.spare_labels = Some(buffer);
            None
        } else {
            Some(buffer)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use crate::synth::{Scene, SceneParams};

    /// A dim scene as the twin's 5 % light gives it: a ground mean near 30 with a texture of
    /// +-2 grey levels, dark rocks (12) under a darker backdrop (9), and white sensor noise of
    /// 6.7 grey levels. `rocks` 0: a bare floor under the backdrop.
    fn dim_scene(rocks: usize) -> Scene {
        Scene::new(SceneParams {
            ground_level: 30,
            ground_noise: 2.0,
            sky_level: 9,
            rock_level: 12,
            rocks,
            sensor_noise: 6.7,
            seed: 1,
            ..SceneParams::default()
        })
        .unwrap()
    }

    /// Verdicts `[stuck, moving, unknown]` over 12 s at 10 fps of `scene` seen from
    /// `offset(i)` metres, fresh sensor noise every frame, counted once a reference exists.
    fn verdicts(scene: &Scene, denoise: DenoiseParams, offset: impl Fn(u64) -> f64) -> [usize; 3] {
        let mut p = Pipeline::new(PipelineParams {
            denoise,
            ..PipelineParams::default()
        })
        .unwrap();
        let mut frame = GrayImage::new(200, 150).unwrap();
        let mut n = [0; 3];
        for i in 0..120 {
            scene.render(offset(i), 1000 + i, &mut frame).unwrap();
            let v = p.process(frame.view(), i as f64 * 0.1).unwrap().verdict;
            if v.unknown_reason == Some(UnknownReason::NoReference) {
                continue;
            }
            let k = match v.kind {
                VerdictKind::Stuck => 0,
                VerdictKind::Moving => 1,
                VerdictKind::Unknown => {
                    assert_eq!(v.unknown_reason, Some(UnknownReason::NoLandmarks));
                    2
                }
            };
            n[k] += 1;
        }
        n
    }

    fn averaged(k: u32) -> DenoiseParams {
        DenoiseParams {
            temporal_frames: k,
            ..DenoiseParams::default()
        }
    }

    /// Standing still in the dim scene: raw, the noise makes landmark regions that come and
    /// go (never Stuck); filtered frame by frame, the rocks' centroids still jitter past the
    /// 2 px tolerance on some frames (a Moving verdict breaks the controller's 4 s
    /// confirmation); averaged over 8 frames, every frame reads Stuck. Driving (1.5 cm a
    /// frame), every variant reads Moving.
    #[test]
    fn averaging_dim_frames_lets_a_stalled_rover_read_stuck() {
        let scene = dim_scene(24);
        let still = |_| 0.0;
        let drive = |i| i as f64 * 0.015;
        assert_eq!(verdicts(&scene, DenoiseParams::off(), still), [0, 70, 0]);
        let single = verdicts(&scene, DenoiseParams::default(), still);
        assert!(single[1] >= 7, "{single:?}");
        for d in [averaged(8), DenoiseParams::low_light()] {
            assert_eq!(verdicts(&scene, d, still), [70, 0, 0], "{d:?}");
            assert_eq!(verdicts(&scene, d, drive), [0, 70, 0], "{d:?}");
        }
        assert_eq!(
            verdicts(&scene, DenoiseParams::default(), drive),
            [0, 70, 0]
        );
    }

    /// Driving over the bare dim floor, the backdrop and the ground mean stay put: with no
    /// landmark the frames read Stuck although the rover moves. `low_light()` requires
    /// landmarks on the frames it filters, so they are Unknown; on a well-lit frame (not
    /// filtered) it changes nothing.
    #[test]
    fn dim_frames_without_landmarks_are_unknown() {
        let scene = dim_scene(0);
        let drive = |i| i as f64 * 0.015;
        let loose = verdicts(&scene, averaged(8), drive);
        assert!(loose[0] >= 60, "{loose:?}");
        assert_eq!(
            verdicts(&scene, DenoiseParams::low_light(), drive),
            [0, 0, 70]
        );
        let lit = Scene::new(SceneParams {
            rocks: 0,
            ..SceneParams::default()
        })
        .unwrap();
        assert_eq!(
            verdicts(&lit, DenoiseParams::low_light(), drive),
            verdicts(&lit, DenoiseParams::off(), drive)
        );
    }

    #[test]
    fn bad_temporal_frames_are_refused_by_name() {
        for k in [0, 3, 6, 128, u32::MAX] {
            let params = PipelineParams {
                denoise: averaged(k),
                ..PipelineParams::default()
            };
            match Pipeline::new(params) {
                Err(Error::Param { name, .. }) => assert_eq!(name, "temporal_frames"),
                other => panic!("temporal_frames {k}: {other:?}"),
            }
        }
        for k in [1, 2, 4, 8, 16, 32, 64] {
            assert!(
                Pipeline::new(PipelineParams {
                    denoise: averaged(k),
                    ..PipelineParams::default()
                })
                .is_ok()
            );
        }
    }

    /// With `low_light()` (filter, temporal average, landmarks required) every dispatch level
    /// gives the reports, masks and denoised frames of the forced scalar path, frame after
    /// frame, while the average builds up and the rover moves.
    #[test]
    fn low_light_reports_are_the_same_at_every_level() {
        use crate::simd::Dispatch;
        let scene = dim_scene(24);
        let params = PipelineParams {
            denoise: DenoiseParams::low_light(),
            ..PipelineParams::default()
        };
        let frames: Vec<GrayImage> = (0..12u64)
            .map(|i| scene.render_image(0.004 * (i / 4) as f64, 300 + i).unwrap())
            .collect();
        let run = |level: Dispatch| {
            let mut p = Pipeline::new(params).unwrap();
            p.set_dispatch(level).unwrap();
            let mut out = Vec::new();
            for (i, f) in frames.iter().enumerate() {
                let report = p.process(f.view(), i as f64 * 0.25).unwrap().clone();
                let denoised = p.denoised.as_ref().map(|d| d.as_raw().to_vec());
                let mask = p.landmark_mask().unwrap().as_raw().to_vec();
                out.push((report, denoised, mask, p.average.frames()));
            }
            out
        };
        let want = run(Dispatch::Scalar);
        // Every frame was filtered and joined the average.
        assert_eq!(want.last().unwrap().3, frames.len() as u64);
        for level in Dispatch::available().chain([Dispatch::Auto]) {
            assert!(run(level) == want, "{level:?} against Scalar");
        }
    }

    /// A frame refused for its timestamp, filtered or not, leaves the average as it was, and a
    /// detector reset starts the average again: the reports equal a pipeline's that never saw
    /// the frame.
    #[test]
    fn refused_frames_and_resets_leave_the_average_as_it_should_be() {
        let scene = dim_scene(24);
        let params = PipelineParams {
            denoise: DenoiseParams::low_light(),
            ..PipelineParams::default()
        };
        let (mut a, mut b) = (
            Pipeline::new(params).unwrap(),
            Pipeline::new(params).unwrap(),
        );
        let frames: Vec<GrayImage> = (0..6)
            .map(|i| scene.render_image(0.0, 50 + i).unwrap())
            .collect();
        for (i, f) in frames.iter().take(3).enumerate() {
            let t = i as f64 * 0.1;
            assert_eq!(
                a.process(f.view(), t).unwrap(),
                b.process(f.view(), t).unwrap()
            );
        }
        // An odd frame at an earlier time: `a` refuses it, `b` never sees it.
        let odd = scene.render_image(0.3, 99).unwrap();
        assert!(matches!(
            a.process(odd.view(), 0.05),
            Err(Error::Timestamp { .. })
        ));
        // A clean frame (no noise: not filtered, which would end the run of filtered frames)
        // at an earlier time is refused before it can restart the average.
        let clean = GrayImage::filled(frames[0].width(), frames[0].height(), 90).unwrap();
        assert!(matches!(
            a.process(clean.view(), 0.05),
            Err(Error::Timestamp { .. })
        ));
        let t = 0.3;
        assert_eq!(
            a.process(frames[3].view(), t).unwrap(),
            b.process(frames[3].view(), t).unwrap()
        );
        // After a reset the next frame starts the average: as a fresh pipeline's first frame.
        a.reset_detector();
        let mut fresh = Pipeline::new(params).unwrap();
        let (ra, rf) = (
            a.process(frames[4].view(), 0.4).unwrap().clone(),
            fresh.process(frames[4].view(), 0.4).unwrap().clone(),
        );
        assert_eq!(ra, rf);
        // Without the reset, `b` averages frame 4 with the frames before it.
        assert_ne!(
            b.process(frames[4].view(), 0.4).unwrap().regions,
            rf.regions
        );
    }
}
