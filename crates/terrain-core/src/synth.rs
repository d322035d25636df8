//! Seeded synthetic terrain: a flat textured ground strewn with dark rocks under a backdrop,
//! rendered as the rover would see it at any forward offset, with per-frame sensor noise.
//!
//! It feeds the demo, the detector's tests, the benches and the Python tests. Dependency-free
//! and deterministic: the same [`SceneParams`] and arguments give the same bytes on every
//! machine (a small [`Rng`] for the scene, integer hashes for the texture and the noise).
//!
//! # Geometry
//! A [`CameraModel`] with a 60 deg horizontal field of view, `0.25 m` above the ground, tilted
//! down just enough that the ground plane's vanishing line is the skyline: rows
//! `0..=horizon_row` are the backdrop and the ground starts right below (without a backdrop the
//! vanishing line sits a quarter of the height above the image). [`Scene::camera`] gives that
//! model, so landmark motion can be turned into metres. The ground texture is fixed in the
//! world, so it moves with the rover; rocks are upright ellipses standing on the ground at fixed
//! world positions. Rendering at a larger forward `offset` (metres) brings everything closer:
//! rocks slide down and apart and grow. (The thesis's own mount, tilted 38.81 deg, sees no
//! skyline at all; [`CameraModel::thesis`] models it.)
//!
//! ```
//! use terrain_core::frame::GrayImage;
//! use terrain_core::synth::{Scene, SceneParams};
//!
//! let scene = Scene::new(SceneParams::default())?; // 200x150, backdrop rows 0..=40
//! let mut frame = GrayImage::new(200, 150)?;
//! scene.render(0.0, 7, &mut frame)?;
//! assert!(frame.row(10).iter().all(|&p| p < 110)); // the backdrop is darker than the ground
//! scene.render(0.5, 8, &mut frame)?; // half a metre further on
//! # Ok::<(), terrain_core::Error>(())
//! ```

use crate::camera::CameraModel;
use crate::error::{Error, FrameError, Result};
use crate::frame::GrayImage;

/// Camera height above the ground, metres.
const CAMERA_HEIGHT_M: f64 = 0.25;
/// Horizontal field of view, degrees.
const HFOV_DEG: f64 = 60.0;
/// Ground texture cell size, metres.
const TEXTURE_CELL_M: f64 = 0.02;
/// Rocks are placed at depths in `[ROCK_NEAR_M, ROCK_NEAR_M + ROCK_DEPTH_M]`.
const ROCK_NEAR_M: f64 = 0.3;
/// Depth of the strip holding the rocks, metres.
const ROCK_DEPTH_M: f64 = 6.0;
/// Rock radii (metres) are uniform in `[ROCK_MIN_R_M, ROCK_MAX_R_M]`.
const ROCK_MIN_R_M: f64 = 0.025;
/// Largest rock radius, metres.
const ROCK_MAX_R_M: f64 = 0.07;
/// Rock height over width.
const ROCK_ASPECT: f64 = 0.6;
/// Nearest distance along the optical axis at which a rock is drawn, metres.
const NEAR_CLIP_M: f64 = 0.05;

/// A small, fast, seeded PRNG (SplitMix64). Not for cryptography.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator from a seed (every seed, 0 included, gives a good sequence).
    pub fn new(seed: u64) -> Self {
        Rng { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.state)
    }

    /// A uniform `f64` in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform `f64` in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// The SplitMix64 / Stafford "mix13" finalizer: a good 64-bit integer hash.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What to generate. `Default` is a 200x150 scene (the thesis's processing size) with a
/// backdrop down to row 40 and 24 rocks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneParams {
    /// Image width, pixels (`>= 1`).
    pub width: usize,
    /// Image height, pixels (`>= 1`; `>= 2` with a backdrop).
    pub height: usize,
    /// The skyline: rows `0..=horizon_row` are backdrop, the ground is below; `None` for no
    /// backdrop (all ground). Must be above the centre row (`2 * horizon_row + 1 < height`).
    pub horizon_row: Option<usize>,
    /// Mean grey level of the ground.
    pub ground_level: u8,
    /// Amplitude of the ground texture, grey levels: the texture is uniform in
    /// `ground_level +- ground_noise`. Finite, `>= 0`.
    pub ground_noise: f64,
    /// Grey level of the backdrop.
    pub sky_level: u8,
    /// Grey level of the rocks.
    pub rock_level: u8,
    /// How many rocks lie in the world strip `0.3..6.3 m` ahead of the start (at most 10 000).
    pub rocks: usize,
    /// Standard deviation of the per-frame sensor noise, grey levels: uniform noise in
    /// `+- sqrt(3) * sensor_noise`, rounded to whole grey levels and added after the lighting
    /// gain (so values below about 0.29 give no noise at all). Finite, `>= 0`.
    pub sensor_noise: f64,
    /// Lighting gain applied to the scene before the noise (1 = as specified). Finite, `>= 0`.
    pub gain: f64,
    /// Seed of the scene (rock layout and texture).
    pub seed: u64,
}

impl SceneParams {
    /// The default scene at another size: the backdrop covers the top `40/150` of the rows.
    pub fn new(width: usize, height: usize) -> Self {
        SceneParams {
            width,
            height,
            horizon_row: Some(height * 40 / 150),
            ..Self::default()
        }
    }

    /// A featureless scene (the thesis's Antarctica case): ground only, no backdrop, no rocks.
    pub fn featureless(width: usize, height: usize) -> Self {
        SceneParams {
            horizon_row: None,
            rocks: 0,
            ..Self::new(width, height)
        }
    }

    /// Checks every field's range; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 {
            return Err(Error::param("width", self.width, "must be >= 1"));
        }
        if self.height == 0 {
            return Err(Error::param("height", self.height, "must be >= 1"));
        }
        if let Some(r) = self.horizon_row {
            // The skyline is the ground's vanishing line, which must lie above the centre row
            // for the camera to look down.
            if 2 * r + 1 >= self.height {
                return Err(Error::param(
                    "horizon_row",
                    r,
                    "the backdrop must end above the centre row (2 * horizon_row + 1 < height)",
                ));
            }
        }
        let non_negative = [
            ("ground_noise", self.ground_noise),
            ("sensor_noise", self.sensor_noise),
            ("gain", self.gain),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::param(name, value, "must be finite and >= 0"));
            }
        }
        if self.rocks > 10_000 {
            return Err(Error::param("rocks", self.rocks, "must be at most 10000"));
        }
        Ok(())
    }
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            width: 200,
            height: 150,
            horizon_row: Some(40),
            ground_level: 140,
            ground_noise: 12.0,
            sky_level: 75,
            rock_level: 50,
            rocks: 24,
            sensor_noise: 2.0,
            gain: 1.0,
            seed: 1,
        }
    }
}

/// A rock in the world: ground position (metres, `x` forward from the start, `y` left) and
/// radius (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rock {
    /// Distance ahead of the starting position, metres.
    pub x: f64,
    /// Lateral position, metres, positive to the left.
    pub y: f64,
    /// Radius, metres (half its width; its height is 0.6 of its width).
    pub radius: f64,
}

/// A rock as it appears in one frame: an upright ellipse standing on row `foot_row`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RockInView {
    /// Column of the centre, pixels.
    pub u: f64,
    /// Row where the rock meets the ground (the bottom of the ellipse), pixels.
    pub foot_row: f64,
    /// Half width, pixels.
    pub half_width: f64,
    /// Half height, pixels.
    pub half_height: f64,
}

/// A generated scene; render it with [`Scene::render`].
#[derive(Debug, Clone)]
pub struct Scene {
    params: SceneParams,
    rocks: Vec<Rock>,
    camera: CameraModel,
    tilt_sin_cos: (f64, f64),
    texture_seed: u64,
}

impl Scene {
    /// Generates the scene (rock layout) from validated parameters.
    pub fn new(params: SceneParams) -> Result<Self> {
        params.validate()?;
        let (w, h) = (params.width, params.height);
        let hfov = HFOV_DEG.to_radians();
        let f = (w as f64 / 2.0) / (hfov / 2.0).tan();
        let cy = (h as f64 - 1.0) / 2.0;
        let vanish = match params.horizon_row {
            Some(r) => r as f64,
            None => -(h as f64) / 4.0,
        };
        // validate() keeps the vanishing line above the centre row, so the tilt is in (0, pi/2).
        let tilt = ((cy - vanish) / f).atan();
        let camera = CameraModel::from_fov(w, h, hfov, CAMERA_HEIGHT_M, tilt)?;
        let mut rng = Rng::new(params.seed);
        let texture_seed = rng.next_u64();
        let half_fov_tan = (hfov / 2.0).tan();
        let rocks = (0..params.rocks)
            .map(|_| {
                let x = rng.range(ROCK_NEAR_M, ROCK_NEAR_M + ROCK_DEPTH_M);
                // Within 90% of the half field of view at that distance.
                let half_span = 0.9 * x * half_fov_tan;
                Rock {
                    x,
                    y: rng.range(-half_span, half_span),
                    radius: rng.range(ROCK_MIN_R_M, ROCK_MAX_R_M),
                }
            })
            .collect();
        Ok(Scene {
            params,
            rocks,
            camera,
            tilt_sin_cos: tilt.sin_cos(),
            texture_seed,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    /// The camera that sees the scene (same size as the frames).
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The rocks in world coordinates.
    pub fn rocks(&self) -> &[Rock] {
        &self.rocks
    }

    /// Changes the lighting gain (finite, `>= 0`) for the next renders.
    pub fn set_gain(&mut self, gain: f64) -> Result<()> {
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(Error::param("gain", gain, "must be finite and >= 0"));
        }
        self.params.gain = gain;
        Ok(())
    }

    /// Where `rock` appears after the rover has moved `offset` metres forward; `None` when it is
    /// behind (or very near) the camera. The ellipse may lie partly or wholly outside the image.
    pub fn rock_in_view(&self, rock: &Rock, offset: f64) -> Option<RockInView> {
        let x = rock.x - offset;
        let foot = self
            .camera
            .ground_to_pixel(nalgebra::Point2::new(x, rock.y))?;
        // Distance of the foot along the optical axis.
        let (s, c) = self.tilt_sin_cos;
        let depth = x * c + self.camera.mount_height() * s;
        if depth.is_nan() || depth <= NEAR_CLIP_M {
            return None;
        }
        let half_width = self.camera.intrinsics().fx * rock.radius / depth;
        Some(RockInView {
            u: foot.x,
            foot_row: foot.y,
            half_width,
            half_height: ROCK_ASPECT * half_width,
        })
    }

    /// Renders the view after `offset` metres of forward travel, with sensor noise seeded by
    /// `frame_seed`, into `dst`, which must be `width` x `height`.
    ///
    /// Errors with [`FrameError::SizeMismatch`] when `dst` has another size, or
    /// [`Error::Param`] when `offset` is not finite.
    pub fn render(&self, offset: f64, frame_seed: u64, dst: &mut GrayImage) -> Result<()> {
        let p = &self.params;
        if dst.width() != p.width || dst.height() != p.height {
            return Err(FrameError::SizeMismatch {
                what: "synthetic frame",
                got_w: dst.width(),
                got_h: dst.height(),
                want_w: p.width,
                want_h: p.height,
            }
            .into());
        }
        if !offset.is_finite() {
            return Err(Error::param("offset", offset, "must be finite metres"));
        }
        let gain = p.gain;
        let noise_table = NoiseTable::new(p.sensor_noise);
        let frame_key = mix64(frame_seed ^ 0xA076_1D64_78BD_642F);
        let sky = quantize(gain * p.sky_level as f64);
        let rock = quantize(gain * p.rock_level as f64);
        // Each rock is projected once per frame and drawn only on the rows it can cover (the
        // rocks in view sorted by their first row, an active list swept down the image): with
        // 10 000 rocks at 1920x1080 a projection per rock and row took seconds a frame.
        let mut spans = self.rock_spans(offset, p.height);
        spans.sort_unstable_by_key(|s| s.0);
        let mut next = 0usize;
        let mut active: Vec<(usize, RockInView)> = Vec::new();
        for (v, row) in dst.rows_mut().enumerate() {
            while let Some(&(top, bottom, view)) = spans.get(next)
                && top <= v
            {
                active.push((bottom, view));
                next += 1;
            }
            active.retain(|&(bottom, _)| bottom >= v);
            // A ground row is a line of constant forward distance; lateral position is linear
            // in the column.
            let ground = if self.is_backdrop(v) {
                None
            } else {
                let vf = v as f64;
                self.camera
                    .pixel_to_ground(0.0, vf)
                    .zip(self.camera.pixel_to_ground(1.0, vf))
            };
            match ground {
                None => row.fill(sky),
                Some((g0, g1)) => {
                    self.texture_row(g0.x + offset, g0.y, g1.y - g0.y, row);
                    draw_rocks_on_row(active.iter().map(|(_, view)| view), v, rock, row);
                }
            }
            noise_table.add_to(mix64(frame_key ^ v as u64), row);
        }
        Ok(())
    }

    /// Fills a ground row at forward distance `x` (world metres) whose column `u` sees lateral
    /// position `y0 + u * dy`: runs of pixels in the same texture cell get the same level.
    fn texture_row(&self, x: f64, y0: f64, dy: f64, row: &mut [u8]) {
        let p = &self.params;
        let iz = fast_floor(x / TEXTURE_CELL_M);
        let row_key = mix64(self.texture_seed ^ (iz as u64).wrapping_mul(0x9E37_79B9));
        let (c0, dc) = (y0 / TEXTURE_CELL_M, dy / TEXTURE_CELL_M);
        let w = row.len();
        let mut u = 0usize;
        while u < w {
            let ix = fast_floor(c0 + u as f64 * dc);
            // First column past this cell (at least one column of progress).
            let exit = if dc < 0.0 {
                (ix as f64 - c0) / dc
            } else if dc > 0.0 {
                (ix as f64 + 1.0 - c0) / dc
            } else {
                w as f64
            };
            let end = if exit.is_nan() {
                w
            } else {
                (exit.ceil().max(0.0) as usize).clamp(u + 1, w)
            };
            let h = mix64(row_key ^ (ix as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
            let level = p.gain * (p.ground_level as f64 + unit_from_bits(h) * p.ground_noise);
            if let Some(run) = row.get_mut(u..end) {
                run.fill(quantize(level));
            }
            u = end;
        }
    }

    /// The rocks in view after `offset` metres, each with the first and last rows (within
    /// `0..height`) it may cover: a superset of the rows [`draw_rocks_on_row`] draws it on.
    fn rock_spans(&self, offset: f64, height: usize) -> Vec<(usize, usize, RockInView)> {
        let last_row = height.saturating_sub(1) as f64;
        self.rocks
            .iter()
            .filter_map(|r| {
                let view = self.rock_in_view(r, offset)?;
                let centre = view.foot_row - view.half_height;
                let top = (centre - view.half_height).floor();
                let bottom = (centre + view.half_height).ceil();
                // Off the image, or NaN bounds (never drawn: the row test fails for NaN too).
                if !(top <= last_row && bottom >= 0.0) {
                    return None;
                }
                // Both are in 0..height after the clamps; `as` saturates infinities.
                Some((top.max(0.0) as usize, bottom.min(last_row) as usize, view))
            })
            .collect()
    }

    /// Renders into a new image (see [`Scene::render`]).
    pub fn render_image(&self, offset: f64, frame_seed: u64) -> Result<GrayImage> {
        let mut img = GrayImage::new(self.params.width, self.params.height)?;
        self.render(offset, frame_seed, &mut img)?;
        Ok(img)
    }

    fn is_backdrop(&self, v: usize) -> bool {
        self.params.horizon_row.is_some_and(|r| v <= r)
    }
}

/// Draws those of `views` that cover row `v` onto `row`, in grey `level`.
fn draw_rocks_on_row<'a>(
    views: impl Iterator<Item = &'a RockInView>,
    v: usize,
    level: u8,
    row: &mut [u8],
) {
    let vf = v as f64;
    let last_col = row.len() as f64 - 1.0;
    for view in views {
        let centre_row = view.foot_row - view.half_height;
        let dy = (vf - centre_row) / view.half_height;
        if dy.is_nan() || dy.abs() >= 1.0 {
            continue;
        }
        let half = view.half_width * (1.0 - dy * dy).sqrt();
        let lo = (view.u - half).ceil().max(0.0);
        let hi = (view.u + half).floor().min(last_col);
        if lo > hi {
            continue;
        }
        // Both ends are in 0..width here.
        let (lo, hi) = (lo as usize, hi as usize);
        if let Some(span) = row.get_mut(lo..=hi) {
            span.fill(level);
        }
    }
}

/// `[-1, 1)` from the top 53 bits.
fn unit_from_bits(h: u64) -> f64 {
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// `floor(x)` as an integer, without a libm call (saturating for huge values).
fn fast_floor(x: f64) -> i64 {
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// Rounds half up and clamps to a grey level (NaN gives 0).
fn quantize(x: f64) -> u8 {
    // `as` truncates toward zero and saturates; after the clamp that is floor(x + 0.5).
    (x.clamp(0.0, 255.0) + 0.5) as u8
}

/// 256 noise values uniform in `[-a, a]` (cell centres, rounded to whole grey levels),
/// `a = sqrt(3) * sigma`, so that their standard deviation is about `sigma` (rounding adds a
/// variance of about 1/12).
struct NoiseTable {
    values: [i16; 256],
    silent: bool,
}

impl NoiseTable {
    fn new(sigma: f64) -> Self {
        let a = sigma * 3f64.sqrt();
        let mut values = [0i16; 256];
        for (k, v) in values.iter_mut().enumerate() {
            // |a| <= sqrt(3) * f64::MAX would overflow i16: `as` saturates.
            *v = (((k as f64 + 0.5) / 128.0 - 1.0) * a).round() as i16;
        }
        NoiseTable {
            values,
            silent: values.iter().all(|&v| v == 0),
        }
    }

    /// Adds noise to every pixel of `row`, from an xorshift64 stream seeded by `seed` (eight
    /// table lookups per 64-bit draw), saturating at 0 and 255.
    fn add_to(&self, seed: u64, row: &mut [u8]) {
        if self.silent {
            return;
        }
        let mut state = seed | 1;
        for chunk in row.chunks_mut(8) {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let mut bits = state;
            for px in chunk {
                let n = self.values[(bits & 0xFF) as usize];
                *px = (i16::from(*px) + n).clamp(0, 255) as u8;
                bits >>= 8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rendering before the rows of each rock were found once per frame (every rock
    /// projected on every row), for a scene without sensor noise: the scene without its rocks,
    /// then the rocks drawn on it.
    fn render_every_rock_on_every_row(scene: &Scene, offset: f64, seed: u64) -> GrayImage {
        let p = scene.params();
        let rock = quantize(p.gain * p.rock_level as f64);
        let mut bare = scene.clone();
        bare.rocks.clear();
        let mut img = bare.render_image(offset, seed).unwrap();
        for (v, row) in img.rows_mut().enumerate() {
            if scene.is_backdrop(v) {
                continue;
            }
            let views: Vec<RockInView> = scene
                .rocks
                .iter()
                .filter_map(|r| scene.rock_in_view(r, offset))
                .collect();
            draw_rocks_on_row(views.iter(), v, rock, row);
        }
        img
    }

    #[test]
    fn rocks_are_drawn_as_when_every_rock_was_tried_on_every_row() {
        for (w, h, rocks, horizon) in [(320, 240, 600, Some(60)), (97, 61, 300, None)] {
            let params = SceneParams {
                rocks,
                horizon_row: horizon,
                sensor_noise: 0.0,
                seed: 7,
                ..SceneParams::new(w, h)
            };
            let scene = Scene::new(params).unwrap();
            for offset in [0.0, 0.7, 3.1] {
                let fast = scene.render_image(offset, 3).unwrap();
                let reference = render_every_rock_on_every_row(&scene, offset, 3);
                assert_eq!(fast.as_raw(), reference.as_raw(), "{w}x{h} at {offset} m");
            }
        }
    }

    #[test]
    fn the_most_rocks_at_full_hd_render() {
        let params = SceneParams {
            rocks: 10_000,
            ..SceneParams::new(1920, 1080)
        };
        let scene = Scene::new(params).unwrap();
        let img = scene.render_image(0.5, 1).unwrap();
        let rock = quantize(scene.params().gain * scene.params().rock_level as f64);
        assert!(img.as_raw().iter().filter(|&&p| p == rock).count() > 1920 * 10);
    }
}
