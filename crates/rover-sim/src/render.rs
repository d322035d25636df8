//! The rover's camera: renders what it sees from its pose on a course into a
//! [`GrayImage`].
//!
//! - Geometry: a [`CameraModel`] (pinhole, mount height, downward tilt; no roll). Every row of
//!   the image sees the flat ground at one forward distance, so the distance, the lateral step
//!   per column and the light falloff are computed once per row when the renderer is built;
//!   per frame only the rover's pose is applied.
//! - Ground: a procedural texture in world coordinates (it moves with the rover), one per zone
//!   kind: tiles with grout, cardboard, sand, the brighter sand of a dune, a dark obstacle; rocks
//!   (the course's [`RockField`]) as dark discs.
//! - Backdrop: above the ground's horizon (the vanishing line, [`CameraModel::horizon_row`]), a
//!   sky and a mountain skyline at infinity, which turns with the rover but does not move when it
//!   drives.
//! - Light: [`Lighting`] presets like the thesis's 5%, 50% and 100% (glowstick, lamp,
//!   fluorescent): the image darkens, a carried light falls off with distance, and sensor noise
//!   grows as the light drops.
//! - Featureless terrain (the thesis's Antarctica case): one grey everywhere, no rocks, and a
//!   backdrop of the same grey (a white-out).
//!
//! Deterministic: the same course, pose, parameters, seed and frame number give the same bytes.
//! No allocation per frame; the noise is an integer hash.
//!
//! The thesis's narrow webcam ([`CameraModel::thesis`], 50 deg assumed) tilted 38.81 deg down
//! sees only ground: its vanishing line lies above the image. [`twin_camera`] keeps the thesis's
//! mount and uses a wide lens so that the backdrop and the horizon are in view.

use crate::course::{Course, Rock, RockField, ZoneKind};
use crate::error::{Error, Result, non_negative};
use crate::hash::{hash32, mix64};
use terrain_core::camera::CameraModel;
use terrain_core::frame::GrayImage;

/// Horizontal field of view (degrees) of [`twin_camera`]: a wide lens, so that the horizon is in
/// view from the thesis's steep mount. An assumption of the twin, not of the thesis.
pub const TWIN_HFOV_DEG: f64 = 110.0;

/// The twin's default camera: the thesis's mount (0.23876 m high, tilted 38.81 deg down,
/// Eq. 4-6) with a [`TWIN_HFOV_DEG`] lens, for a `width` x `height` image (default 200x150).
pub fn twin_camera(width: usize, height: usize) -> Result<CameraModel> {
    CameraModel::from_fov(
        width,
        height,
        TWIN_HFOV_DEG.to_radians(),
        CameraModel::THESIS_MOUNT_HEIGHT_M,
        CameraModel::THESIS_TILT_DEG.to_radians(),
    )
    .map_err(|e| Error::param("camera", e, "invalid camera model"))
}

/// Scene lighting and the camera's response to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Light level in `(0, 1]` (1 = the thesis's fluorescent 100%).
    pub level: f64,
    /// For a light carried by the rover (glowstick, lamp): the distance in metres at which the
    /// ground gets half the light; `None` for even room light.
    pub falloff: Option<f64>,
    /// Sensor noise (grey levels, standard deviation) at full light; it grows as
    /// `1 / sqrt(level)` in lower light (the camera's gain amplifies it).
    pub noise: f64,
}

impl Lighting {
    /// The thesis's 5% (a glowstick): dark, a short reach, noisy.
    pub fn glowstick() -> Self {
        Lighting {
            level: 0.05,
            falloff: Some(0.6),
            noise: 1.5,
        }
    }

    /// The thesis's 50% (a lamp).
    pub fn lamp() -> Self {
        Lighting {
            level: 0.5,
            falloff: Some(2.5),
            noise: 1.5,
        }
    }

    /// The thesis's 100% (fluorescent room light): even.
    pub fn fluorescent() -> Self {
        Lighting {
            level: 1.0,
            falloff: None,
            noise: 1.5,
        }
    }

    /// The preset for a thesis percentage: 5, 50 or 100.
    pub fn thesis_percent(percent: u32) -> Result<Self> {
        match percent {
            5 => Ok(Self::glowstick()),
            50 => Ok(Self::lamp()),
            100 => Ok(Self::fluorescent()),
            p => Err(Error::param(
                "lighting",
                p,
                "the thesis's levels are 5, 50 and 100 (%)",
            )),
        }
    }

    /// Checks the fields are finite and in range.
    pub fn validate(&self) -> Result<()> {
        if !(self.level.is_finite() && self.level > 0.0 && self.level <= 1.0) {
            return Err(Error::param(
                "lighting.level",
                self.level,
                "must be in (0, 1]",
            ));
        }
        if let Some(f) = self.falloff {
            crate::error::positive("lighting.falloff", f)?;
        }
        non_negative("lighting.noise", self.noise)?;
        Ok(())
    }

    /// Image brightness gain: the camera's auto-exposure recovers part of the lost light,
    /// so the image scales as `sqrt(level)`.
    pub fn gain(&self) -> f64 {
        self.level.sqrt()
    }

    /// Sensor noise standard deviation (grey levels) at this level: `noise / sqrt(level)`.
    pub fn noise_sigma(&self) -> f64 {
        self.noise / self.level.sqrt()
    }

    /// Light reaching the ground `d` metres away, relative to the nearest ground.
    pub fn falloff_at(&self, d: f64) -> f64 {
        match self.falloff {
            None => 1.0,
            Some(f) => 1.0 / (1.0 + (d / f) * (d / f)),
        }
    }
}

/// The backdrop above the horizon: a sky and a mountain skyline at infinity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backdrop {
    /// Sky grey under full light.
    pub sky: u8,
    /// Mountain grey under full light.
    pub mountains: u8,
    /// Lowest elevation of the skyline above the horizon (degrees, `>= 0`).
    pub min_elevation_deg: f64,
    /// Highest elevation of the skyline (degrees, `>= min_elevation_deg`, `< 90`).
    pub max_elevation_deg: f64,
    /// Distance (m) at which a carried light is evaluated for the backdrop.
    pub distance: f64,
}

impl Default for Backdrop {
    fn default() -> Self {
        Backdrop {
            sky: 105,
            mountains: 70,
            min_elevation_deg: 1.5,
            max_elevation_deg: 10.0,
            distance: 3.0,
        }
    }
}

/// Everything the renderer needs besides the camera and the course.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderParams {
    /// The light.
    pub lighting: Lighting,
    /// The backdrop.
    pub backdrop: Backdrop,
    /// Featureless terrain (the thesis's Antarctica case): no texture, no rocks, and a backdrop
    /// of the ground's grey.
    pub featureless: bool,
    /// The grey of featureless terrain under full light.
    pub featureless_level: u8,
    /// Texture contrast multiplier in `[0, 4]` (1 = the zone kinds' own contrast).
    pub contrast: f64,
    /// Seed of the sensor noise and the skyline.
    pub seed: u64,
    /// Where the camera sits ahead of the rover's reference point, in metres.
    pub camera_offset: f64,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            lighting: Lighting::fluorescent(),
            backdrop: Backdrop::default(),
            featureless: false,
            featureless_level: 200,
            contrast: 1.0,
            seed: 1,
            camera_offset: 0.0,
        }
    }
}

impl RenderParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.lighting.validate()?;
        let b = &self.backdrop;
        non_negative("backdrop.min_elevation_deg", b.min_elevation_deg)?;
        if !(b.max_elevation_deg.is_finite()
            && b.max_elevation_deg >= b.min_elevation_deg
            && b.max_elevation_deg < 90.0)
        {
            return Err(Error::param(
                "backdrop.max_elevation_deg",
                b.max_elevation_deg,
                "must be in [min_elevation_deg, 90)",
            ));
        }
        crate::error::positive("backdrop.distance", b.distance)?;
        if !(self.contrast.is_finite() && (0.0..=4.0).contains(&self.contrast)) {
            return Err(Error::param("contrast", self.contrast, "must be in [0, 4]"));
        }
        if !self.camera_offset.is_finite() {
            return Err(Error::param(
                "camera_offset",
                self.camera_offset,
                "must be finite",
            ));
        }
        Ok(())
    }
}

/// Where the camera is: the rover's pose on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Forward world position (m).
    pub x: f64,
    /// Left world position (m).
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x).
    pub heading: f64,
}

impl From<&crate::physics::RoverState> for Pose {
    fn from(s: &crate::physics::RoverState) -> Self {
        Pose {
            x: s.x,
            y: s.y,
            heading: s.heading,
        }
    }
}

/// Precomputed geometry of one image row.
#[derive(Debug, Clone, Copy)]
struct RowGeom {
    /// The row sees the ground.
    ground: bool,
    /// Forward distance of the row's ground (m), camera-relative.
    fwd: f64,
    /// Lateral (left) ground coordinate at column 0 (m).
    left0: f64,
    /// Lateral change per column (m).
    dleft: f64,
    /// Light gain, Q8 fixed point, including the falloff at this distance.
    gain_q8: i32,
    /// Smallest texel shift for this row: a texel at least as large as a pixel's footprint.
    lod: u32,
}

/// Ground texture of one zone, precomputed from the course.
#[derive(Debug, Clone, Copy)]
struct ZoneTex {
    /// Fixed-point start (inclusive).
    start: i64,
    /// Fixed-point end (exclusive).
    end: i64,
    kind: TexKind,
    base: i32,
    amp: i32,
    rocks: bool,
    rock_level: i32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum TexKind {
    Tile,
    /// Square texels of `2^(shift - 32)` m.
    Grain {
        shift: u32,
    },
    Flat,
}

/// Renders camera frames of a rover on one course. Build once; [`Renderer::render`] allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    params: RenderParams,
    rows: Vec<RowGeom>,
    zones: Vec<ZoneTex>,
    rocks: RockField,
    rocks_on: bool,
    rock_shift: u32,
    skyline: Vec<f32>,
    noise: Vec<i8>,
    sky_q: i32,
    mountain_q: i32,
    width: usize,
    height: usize,
}

/// Fractional bits of the fixed-point world coordinates.
const FIXED_BITS: u32 = 32;
/// One metre in fixed point.
const FIXED_ONE: f64 = (1u64 << FIXED_BITS) as f64;
/// Tile side of the tiled floor: 2^-2 m = 0.25 m, as a shift of fixed-point coordinates.
const TILE_SHIFT: u32 = FIXED_BITS - 2;
/// Fixed-point position within a tile.
const TILE_MASK: i64 = (1i64 << TILE_SHIFT) - 1;
/// Grout width: 6 mm, fixed point.
const GROUT_FIXED: i64 = (0.006 * FIXED_ONE) as i64;
/// Fine texture of a tile: 2^-8 m (3.9 mm) texels.
const TILE_FINE_SHIFT: u32 = FIXED_BITS - 8;
/// Farthest ground distance considered (m); beyond it rows use this distance.
const MAX_DISTANCE: f64 = 1.0e3;

impl Renderer {
    /// A renderer for `camera` on `course` with `params`; refused if the parameters are out of
    /// range.
    pub fn new(camera: CameraModel, course: &Course, params: RenderParams) -> Result<Self> {
        params.validate()?;
        Ok(Self::build(camera, course, params, Spare::default()))
    }

    /// Makes this renderer the one [`Renderer::new`] would build for `camera`, `course` and
    /// `params`, in the buffers it already has (the noise table, the row geometry, the zones):
    /// a restarted run leaves the allocator's heap as it was. Refused, leaving the renderer as
    /// it was, if the parameters are out of range.
    ///
    /// ```
    /// # use rover_sim::course::Course;
    /// # use rover_sim::render::{twin_camera, Pose, RenderParams, Renderer};
    /// let course = Course::long_run(1).unwrap();
    /// let mut r = Renderer::new(twin_camera(80, 60).unwrap(), &course, RenderParams::default())
    ///     .unwrap();
    /// let params = RenderParams { seed: 7, ..RenderParams::default() };
    /// r.renew(twin_camera(80, 60).unwrap(), &course, params).unwrap();
    /// let mut fresh = Renderer::new(twin_camera(80, 60).unwrap(), &course, params).unwrap();
    /// let pose = Pose { x: 0.5, y: 0.0, heading: 0.0 };
    /// assert_eq!(r.render_new(&pose, 3).unwrap(), fresh.render_new(&pose, 3).unwrap());
    /// ```
    pub fn renew(
        &mut self,
        camera: CameraModel,
        course: &Course,
        params: RenderParams,
    ) -> Result<()> {
        params.validate()?;
        let spare = Spare {
            rows: std::mem::take(&mut self.rows),
            zones: std::mem::take(&mut self.zones),
            skyline: std::mem::take(&mut self.skyline),
            noise: std::mem::take(&mut self.noise),
        };
        *self = Self::build(camera, course, params, spare);
        Ok(())
    }

    /// The renderer for valid `params`, in `spare`'s buffers.
    fn build(camera: CameraModel, course: &Course, params: RenderParams, spare: Spare) -> Self {
        let Spare {
            mut rows,
            zones: mut zone_buf,
            mut skyline,
            mut noise,
        } = spare;
        let k = *camera.intrinsics();
        let (width, height) = (k.width, k.height);
        let (s, c) = camera.tilt().sin_cos();
        let h = camera.mount_height();
        let lighting = params.lighting;
        let gain = lighting.gain();
        rows.clear();
        rows.reserve(height);
        for v in 0..height {
            let yc = (v as f64 - k.cy) / k.fy;
            let descent = s + yc * c;
            let ground = v as f64 > camera.horizon_row() && descent > 0.0;
            let t = if ground {
                (h / descent).min(MAX_DISTANCE)
            } else {
                MAX_DISTANCE
            };
            let fwd = t * (c - yc * s);
            // Lateral (left) coordinate: -t * (u - cx) / fx.
            let left0 = t * k.cx / k.fx;
            let dleft = -t / k.fx;
            let g = gain * lighting.falloff_at(fwd.max(0.0));
            rows.push(RowGeom {
                ground,
                fwd: params.camera_offset + fwd,
                left0,
                dleft,
                gain_q8: (g * 256.0).round() as i32,
                lod: 0,
            });
        }
        // A pixel's footprint on the ground: the larger of its lateral step and the forward
        // step to the next row; the row's texels are at least that large (a power of two).
        for v in 0..rows.len() {
            let here = rows[v];
            let next_fwd = rows.get(v + 1).map_or(here.fwd, |r| r.fwd);
            let footprint = here.dleft.abs().max((here.fwd - next_fwd).abs());
            let lod = if here.ground && footprint > 0.0 && footprint.is_finite() {
                (FIXED_BITS as f64 + footprint.log2().floor()).clamp(0.0, 62.0) as u32
            } else {
                0
            };
            rows[v].lod = lod;
        }
        let contrast = params.contrast;
        zone_buf.clear();
        zone_buf.extend(course.zones().iter().map(|z| {
            let base = z.props.level as i32;
            let (kind, amp) = match z.kind {
                ZoneKind::Tile => (TexKind::Tile, 6.0),
                ZoneKind::Solid => (
                    TexKind::Grain {
                        shift: FIXED_BITS - 7,
                    },
                    6.0,
                ),
                ZoneKind::LooseSand => (
                    TexKind::Grain {
                        shift: FIXED_BITS - 8,
                    },
                    14.0,
                ),
                ZoneKind::Dune { .. } => (
                    TexKind::Grain {
                        shift: FIXED_BITS - 8,
                    },
                    10.0,
                ),
                ZoneKind::Obstacle { .. } => (TexKind::Flat, 0.0),
            };
            ZoneTex {
                start: to_fixed(z.start),
                end: to_fixed(z.end),
                kind,
                base,
                amp: (amp * contrast).round() as i32,
                rocks: z.props.rocks,
                rock_level: (course.rocks.darkness * base as f64).round() as i32,
            }
        }));
        let mut zones = zone_buf;
        if let Some(first) = zones.first_mut() {
            first.start = i64::MIN;
        }
        if let Some(last) = zones.last_mut() {
            last.end = i64::MAX;
        }
        let bd = params.backdrop;
        let bgain = gain * lighting.falloff_at(bd.distance);
        let (sky_q, mountain_q) = if params.featureless {
            let l = (params.featureless_level as f64 * bgain).round() as i32;
            (l, l)
        } else {
            (
                (bd.sky as f64 * bgain).round() as i32,
                (bd.mountains as f64 * bgain).round() as i32,
            )
        };
        skyline.clear();
        skyline.resize(width, 0.0);
        fill_noise_table(&mut noise, lighting.noise_sigma(), params.seed);
        Renderer {
            camera,
            params,
            rows,
            zones,
            rocks: course.rocks,
            rocks_on: !course.rocks.is_empty(),
            rock_shift: (FIXED_BITS as i32 + course.rocks.cell_log2()).clamp(0, 62) as u32,
            skyline,
            noise,
            sky_q,
            mountain_q,
            width,
            height,
        }
    }

    /// The camera.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The parameters.
    pub fn params(&self) -> &RenderParams {
        &self.params
    }

    /// `(width, height)` of the frames.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Renders frame number `frame` (it seeds the sensor noise) seen from `pose` into `out`,
    /// resizing it to the camera's size if needed (no allocation once it has that size).
    pub fn render(&mut self, pose: &Pose, frame: u64, out: &mut GrayImage) -> Result<()> {
        if out.dimensions() != (self.width, self.height) {
            out.resize(self.width, self.height)
                .map_err(|e| Error::Frame(e.to_string()))?;
        }
        let w = self.width;
        self.render_into(pose, frame, out.as_raw_mut(), w)
    }

    /// Allocating convenience: a new frame.
    pub fn render_new(&mut self, pose: &Pose, frame: u64) -> Result<GrayImage> {
        let mut img =
            GrayImage::new(self.width, self.height).map_err(|e| Error::Frame(e.to_string()))?;
        self.render(pose, frame, &mut img)?;
        Ok(img)
    }

    /// The kernel: renders into `dst`, rows `stride` bytes apart. Refused if the pose is not
    /// finite, `stride < width` or `dst` is shorter than `(height - 1) * stride + width`.
    pub fn render_into(
        &mut self,
        pose: &Pose,
        frame: u64,
        dst: &mut [u8],
        stride: usize,
    ) -> Result<()> {
        let (w, h) = (self.width, self.height);
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.heading.is_finite()) {
            return Err(Error::param(
                "pose",
                format!("({}, {}, {})", pose.x, pose.y, pose.heading),
                "must be finite",
            ));
        }
        if stride < w {
            return Err(Error::Frame(format!(
                "stride {stride} is smaller than the width {w}"
            )));
        }
        let needed = (h - 1).saturating_mul(stride).saturating_add(w);
        if dst.len() < needed {
            return Err(Error::Frame(format!(
                "buffer has {} bytes but a {w}x{h} frame with stride {stride} needs {needed}",
                dst.len()
            )));
        }
        self.update_skyline(pose.heading);
        let (sh, ch) = pose.heading.sin_cos();
        // Per frame, the noise table is read in another order: pixel i takes entry
        // (i * mul + off) mod len, with an odd `mul` (a bijection) drawn from the seed and frame.
        let k = mix64(self.params.seed ^ frame.wrapping_mul(0xa24b_aed4_963e_e407));
        let noise = NoiseSampler {
            table: &self.noise,
            mul: (k as u32) | 1,
            off: (k >> 32) as u32,
        };
        let featureless = self.params.featureless;
        let flat = self.params.featureless_level as i32;
        let mut zi = 0usize;
        for (v, (row, geom)) in dst
            .chunks_mut(stride)
            .zip(self.rows.iter())
            .enumerate()
            .take(h)
        {
            let Some(row) = row.get_mut(..w) else {
                break;
            };
            let idx0 = (v * w) as u32;
            if !geom.ground {
                let sky = self.sky_q;
                let mtn = self.mountain_q;
                for (u, (px, &top)) in row.iter_mut().zip(self.skyline.iter()).enumerate() {
                    let base = if v as f32 >= top { mtn } else { sky };
                    *px = noise.add(base, idx0 + u as u32);
                }
                continue;
            }
            // World coordinates of the row's ground, linear in the column.
            let (f, l0, dl) = (geom.fwd, geom.left0, geom.dleft);
            let wx = pose.x + f * ch - l0 * sh;
            let wy = pose.y + f * sh + l0 * ch;
            let g = geom.gain_q8;
            if featureless {
                let base = (flat * g) >> 8;
                for (u, px) in row.iter_mut().enumerate() {
                    *px = noise.add(base, idx0 + u as u32);
                }
                continue;
            }
            // World coordinates in fixed point (32 fractional bits of a metre), stepped exactly
            // per column; texture and rock cells are bit shifts of them.
            let mut fx = to_fixed(wx);
            let mut fy = to_fixed(wy);
            let dfx = to_fixed(-dl * sh);
            let dfy = to_fixed(dl * ch);
            let mut z = self.zone_for(fx, &mut zi);
            let mut cell = RockCell::NONE;
            let mut tex = TexCell::NONE;
            for (u, px) in row.iter_mut().enumerate() {
                if fx < z.start || fx >= z.end {
                    z = self.zone_for(fx, &mut zi);
                    tex = TexCell::NONE;
                }
                let albedo = self.albedo(&z, fx, fy, geom.lod, &mut cell, &mut tex);
                *px = noise.add((albedo * g) >> 8, idx0 + u as u32);
                fx = fx.wrapping_add(dfx);
                fy = fy.wrapping_add(dfy);
            }
        }
        Ok(())
    }

    /// The zone texture at fixed-point world x, starting the search from the last zone used.
    /// The first zone extends to minus infinity and the last to plus infinity.
    #[inline]
    fn zone_for(&self, x: i64, zi: &mut usize) -> ZoneTex {
        let n = self.zones.len();
        let mut i = (*zi).min(n.saturating_sub(1));
        while i > 0 && self.zones.get(i).is_some_and(|z| x < z.start) {
            i -= 1;
        }
        while i + 1 < n && self.zones.get(i).is_some_and(|z| x >= z.end) {
            i += 1;
        }
        *zi = i;
        self.zones.get(i).copied().unwrap_or(ZoneTex {
            start: i64::MIN,
            end: i64::MAX,
            kind: TexKind::Flat,
            base: 128,
            amp: 0,
            rocks: false,
            rock_level: 0,
        })
    }

    /// Ground grey (full light, 0-255 scale) at fixed-point world `(x, y)` in zone `z`; `lod`
    /// is the row's smallest texel shift (coarser texels far away, where a pixel covers more
    /// ground). `cell` and `tex` cache the rock and texture cells last looked at: neighbouring
    /// pixels mostly share them.
    #[inline(always)]
    fn albedo(
        &self,
        z: &ZoneTex,
        x: i64,
        y: i64,
        lod: u32,
        cell: &mut RockCell,
        tex: &mut TexCell,
    ) -> i32 {
        if z.rocks && self.rocks_on {
            let (i, j) = (x >> self.rock_shift, y >> self.rock_shift);
            if i != cell.i || j != cell.j {
                *cell = RockCell {
                    i,
                    j,
                    rock: self.rocks.rock_in_cell(i, j),
                };
            }
            if let Some(r) = cell.rock {
                let (dx, dy) = (from_fixed(x) - r.x, from_fixed(y) - r.y);
                if dx * dx + dy * dy <= r.radius * r.radius {
                    return z.rock_level;
                }
            }
        }
        match z.kind {
            TexKind::Flat => z.base,
            TexKind::Grain { shift } => {
                let sh = shift.max(lod);
                let (i, j) = (x >> sh, y >> sh);
                if i != tex.i || j != tex.j {
                    *tex = TexCell {
                        i,
                        j,
                        value: z.base + spread32(tex_hash(0x5eed ^ sh, i, j), z.amp),
                    };
                }
                tex.value
            }
            TexKind::Tile => {
                let frac_x = x & TILE_MASK;
                let frac_y = y & TILE_MASK;
                if frac_x < GROUT_FIXED || frac_y < GROUT_FIXED {
                    // Grout: darker, but not as dark as a landmark.
                    return z.base * 7 / 8;
                }
                let sh = TILE_FINE_SHIFT.max(lod);
                let (i, j) = (x >> sh, y >> sh);
                if i != tex.i || j != tex.j {
                    let tile = spread32(tex_hash(0x711e, x >> TILE_SHIFT, y >> TILE_SHIFT), z.amp);
                    let fine = spread32(tex_hash(0xf1e ^ sh, i, j), z.amp / 2);
                    *tex = TexCell {
                        i,
                        j,
                        value: z.base + tile + fine,
                    };
                }
                tex.value
            }
        }
    }

    /// The skyline's image row per column for this heading.
    fn update_skyline(&mut self, heading: f64) {
        let k = *self.camera.intrinsics();
        let (s, c) = self.camera.tilt().sin_cos();
        let bd = self.params.backdrop;
        let seed = mix64(self.params.seed ^ 0x5c7_11e);
        let ph = [
            crate::hash::unit_f64(seed) * std::f64::consts::TAU,
            crate::hash::unit_f64(mix64(seed ^ 1)) * std::f64::consts::TAU,
            crate::hash::unit_f64(mix64(seed ^ 2)) * std::f64::consts::TAU,
        ];
        let (e0, e1) = (
            bd.min_elevation_deg.to_radians(),
            bd.max_elevation_deg.to_radians(),
        );
        for (u, top) in self.skyline.iter_mut().enumerate() {
            let xc = (u as f64 - k.cx) / k.fx;
            // Azimuth (left positive) of the column at the horizon.
            let a_rel = (-xc * c).atan();
            let az = heading + a_rel;
            let wave = (0.5 * (3.0 * az + ph[0]).sin()
                + 0.3 * (7.0 * az + ph[1]).sin()
                + 0.2 * (13.0 * az + ph[2]).sin())
                * 0.5
                + 0.5;
            let e = e0 + (e1 - e0) * wave;
            let (se, ce) = e.sin_cos();
            let ca = a_rel.cos();
            // Direction (forward, left, up) projected into the camera.
            let dy = -s * ce * ca - c * se;
            let dz = c * ce * ca - s * se;
            *top = if dz > 1e-9 {
                (k.cy + k.fy * dy / dz) as f32
            } else {
                f32::NEG_INFINITY
            };
        }
    }
}

/// The rock cell last looked at.
#[derive(Debug, Clone, Copy)]
struct RockCell {
    i: i64,
    j: i64,
    rock: Option<Rock>,
}

impl RockCell {
    const NONE: RockCell = RockCell {
        i: i64::MIN,
        j: i64::MIN,
        rock: None,
    };
}

/// The texture cell last looked at and its grey.
#[derive(Debug, Clone, Copy)]
struct TexCell {
    i: i64,
    j: i64,
    value: i32,
}

impl TexCell {
    const NONE: TexCell = TexCell {
        i: i64::MIN,
        j: i64::MIN,
        value: 0,
    };
}

/// A cheap 32-bit hash of a texture cell.
#[inline(always)]
fn tex_hash(seed: u32, i: i64, j: i64) -> u32 {
    let mut h = (i as u32).wrapping_mul(0x9e37_79b1) ^ (j as u32).wrapping_mul(0x85eb_ca77) ^ seed;
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// A signed spread in `[-amp, amp]` from a 32-bit hash.
#[inline(always)]
fn spread32(h: u32, amp: i32) -> i32 {
    let r = (h >> 16) as i32; // 0..65535
    ((r - 32768) * amp) >> 15
}

/// Metres to fixed point (saturating; positions beyond about 2e9 m are clamped).
#[inline(always)]
fn to_fixed(m: f64) -> i64 {
    (m * FIXED_ONE) as i64
}

/// Fixed point to metres.
#[inline(always)]
fn from_fixed(f: i64) -> f64 {
    f as f64 * (1.0 / FIXED_ONE)
}

/// Length of the noise table (a power of two).
const NOISE_LEN: usize = 1 << 18;

/// A table of near-Gaussian sensor noise (grey levels, standard deviation `sigma`): each entry
/// the sum of four uniform bytes of an integer hash, centred and scaled, written over `table`
/// (in its buffer once it has held a table). Built once per renderer.
fn fill_noise_table(table: &mut Vec<i8>, sigma: f64, seed: u64) {
    let key = (mix64(seed ^ 0x0153) >> 32) as u32;
    table.clear();
    table.reserve_exact(NOISE_LEN);
    table.extend((0..NOISE_LEN as u32).map(|i| {
        let r = hash32(key, i);
        let sum = (r & 0xff) + ((r >> 8) & 0xff) + ((r >> 16) & 0xff) + (r >> 24);
        // Sum of 4 uniform bytes: mean 510, sd 147.8.
        let n = (sum as f64 - 510.0) / 147.8 * sigma;
        n.round().clamp(-127.0, 127.0) as i8
    }));
}

/// Buffers of a previous renderer for the next one to fill ([`Renderer::renew`]).
#[derive(Default)]
struct Spare {
    rows: Vec<RowGeom>,
    zones: Vec<ZoneTex>,
    skyline: Vec<f32>,
    noise: Vec<i8>,
}

/// One frame's reading order of the noise table.
struct NoiseSampler<'a> {
    table: &'a [i8],
    mul: u32,
    off: u32,
}

impl NoiseSampler<'_> {
    /// `base` plus the noise of pixel `idx`, clamped to a byte.
    #[inline(always)]
    fn add(&self, base: i32, idx: u32) -> u8 {
        let j = idx.wrapping_mul(self.mul).wrapping_add(self.off) as usize & (NOISE_LEN - 1);
        let n = self.table.get(j).copied().unwrap_or(0) as i32;
        (base + n).clamp(0, 255) as u8
    }
}
