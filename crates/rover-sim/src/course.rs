//! Terrain courses: a path of zones along the world x axis (metres), with rocks placed by seed.
//!
//! A course is data. The thesis's three test set-ups (Section 3.2.3) are built in as TOML files
//! ([`Course::builtin`]): a tiled floor with an obstacle, loose sand, and solid ground (the
//! thesis's cardboard) followed by a sand dune. Users write their own in the same format:
//!
//! ```toml
//! name = "my-course"
//! description = "Cardboard, then a dune, then cardboard."
//! start_x = 0.0                # where the rover starts (m)
//!
//! [rocks]                      # dark landmarks, placed by seed (all fields optional)
//! density = 5.0                # rocks per square metre
//! min_radius = 0.01            # m
//! max_radius = 0.03            # m
//! darkness = 0.35              # rock grey = darkness * ground grey
//! seed = 1
//!
//! [[zones]]                    # zones follow each other from x = 0
//! kind = "solid"               # tile | solid | loose_sand | dune | obstacle
//! length = 1.0                 # m
//!
//! [[zones]]
//! kind = "dune"
//! length = 0.12
//! height = 0.08                # m; dunes and obstacles need a height
//! leg_efficiency = 0.5         # optional overrides of the kind's defaults
//! ```
//!
//! Before the first zone the ground is the first zone; past the last, the last zone.

use crate::error::{Error, Result};
use crate::hash::{hash2, unit_f64};
use serde::Deserialize;

/// What the ground is made of in one zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ZoneKind {
    /// A tiled floor: firm, wheels grip well (thesis set-up 1).
    Tile,
    /// Solid ground such as the thesis's cardboard: firm, slightly less grip than tile.
    Solid,
    /// Loose sand: the wheels spin (drive efficiency near zero) and sink (thesis set-up 2).
    LooseSand,
    /// A sand dune of the given height (m): it stalls the wheels; the legs' push gets over it,
    /// slowly (thesis set-up 3).
    Dune {
        /// Height of the dune's crest above the ground, in metres.
        height: f64,
    },
    /// A rigid obstacle of the given height (m) on firm ground (the obstacle of thesis set-up 1):
    /// it stalls the wheels; the legs climb it.
    Obstacle {
        /// Height of the obstacle, in metres.
        height: f64,
    },
}

impl ZoneKind {
    /// The name used in TOML (`tile`, `solid`, `loose_sand`, `dune`, `obstacle`).
    pub fn name(&self) -> &'static str {
        match self {
            ZoneKind::Tile => "tile",
            ZoneKind::Solid => "solid",
            ZoneKind::LooseSand => "loose_sand",
            ZoneKind::Dune { .. } => "dune",
            ZoneKind::Obstacle { .. } => "obstacle",
        }
    }

    /// Whether wheels stall here (dunes and obstacles).
    pub fn stalls_wheels(&self) -> bool {
        matches!(self, ZoneKind::Dune { .. } | ZoneKind::Obstacle { .. })
    }

    /// The kind's default physical and visual properties.
    pub fn default_props(&self) -> ZoneProps {
        match self {
            ZoneKind::Tile => ZoneProps {
                efficiency: 0.97,
                sinkage: 0.0,
                leg_efficiency: 0.9,
                level: 175,
                rocks: true,
            },
            ZoneKind::Solid => ZoneProps {
                efficiency: 0.93,
                sinkage: 0.002,
                leg_efficiency: 0.85,
                level: 150,
                rocks: true,
            },
            ZoneKind::LooseSand => ZoneProps {
                efficiency: 0.01,
                sinkage: 0.035,
                leg_efficiency: 0.3,
                level: 185,
                rocks: true,
            },
            ZoneKind::Dune { .. } => ZoneProps {
                efficiency: 0.0,
                sinkage: 0.03,
                leg_efficiency: 0.5,
                level: 200,
                rocks: true,
            },
            ZoneKind::Obstacle { .. } => ZoneProps {
                efficiency: 0.0,
                sinkage: 0.0,
                leg_efficiency: 0.6,
                level: 95,
                rocks: false,
            },
        }
    }
}

/// Physical and visual properties of a zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoneProps {
    /// Drive efficiency in `[0, 1]`: ground speed / wheel surface speed once the wheels grip
    /// (1 = no slip; near 0 = the wheels spin in place; 0 in a dune = the wheels stall).
    pub efficiency: f64,
    /// Sinkage the wheels reach while spinning here, in metres (`>= 0`).
    pub sinkage: f64,
    /// Fraction in `[0, 1]` of the legs' push stride that becomes forward motion here.
    pub leg_efficiency: f64,
    /// Grey level of the ground under full light (0-255).
    pub level: u8,
    /// Whether rocks lie in this zone.
    pub rocks: bool,
}

/// One zone of a course: `[start, end)` along x, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zone {
    /// What the ground is.
    pub kind: ZoneKind,
    /// Where it starts (m).
    pub start: f64,
    /// Where it ends (m, exclusive).
    pub end: f64,
    /// Its properties (the kind's defaults, overridden by the course file).
    pub props: ZoneProps,
}

impl Zone {
    /// Whether `x` lies in `[start, end)`.
    pub fn contains(&self, x: f64) -> bool {
        x >= self.start && x < self.end
    }
}

/// Dark landmarks on the ground, placed procedurally by seed: the ground is cut into square
/// cells and each cell holds at most one rock, decided by a hash of the seed and the cell.
/// The same seed always gives the same rocks, over a ground of any extent, with no storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RockField {
    /// Mean number of rocks per square metre (`>= 0`).
    pub density: f64,
    /// Smallest rock radius (m, `> 0`).
    pub min_radius: f64,
    /// Largest rock radius (m, `>= min_radius`).
    pub max_radius: f64,
    /// Rock grey as a fraction of the ground's grey, in `[0, 1)`.
    pub darkness: f64,
    /// The seed.
    pub seed: u64,
    cell: f64,
    cell_log2: i32,
    threshold: u64,
}

/// One rock: a dark disc on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rock {
    /// Centre, forward world coordinate (m).
    pub x: f64,
    /// Centre, left world coordinate (m).
    pub y: f64,
    /// Radius (m).
    pub radius: f64,
}

impl RockField {
    /// A rock field; refused unless `density >= 0`, `0 < min_radius <= max_radius` and
    /// `0 <= darkness < 1` (all finite) and at most one rock per cell of `4 * max_radius` fits.
    pub fn new(
        density: f64,
        min_radius: f64,
        max_radius: f64,
        darkness: f64,
        seed: u64,
    ) -> Result<Self> {
        crate::error::non_negative("rocks.density", density)?;
        crate::error::positive("rocks.min_radius", min_radius)?;
        crate::error::positive("rocks.max_radius", max_radius)?;
        if max_radius < min_radius {
            return Err(Error::param(
                "rocks.max_radius",
                max_radius,
                "must be >= rocks.min_radius",
            ));
        }
        if !(darkness.is_finite() && (0.0..1.0).contains(&darkness)) {
            return Err(Error::param(
                "rocks.darkness",
                darkness,
                "must be finite and in [0, 1)",
            ));
        }
        if !(1e-4..=100.0).contains(&max_radius) {
            return Err(Error::param(
                "rocks.max_radius",
                max_radius,
                "must be in [0.0001, 100] m",
            ));
        }
        // The smallest power of two at least 4 * max_radius: every rock fits in its cell with
        // room to move, and cell indices are bit shifts of fixed-point coordinates.
        let cell_log2 = (4.0 * max_radius).log2().ceil() as i32;
        let cell = 2f64.powi(cell_log2);
        let p = density * cell * cell;
        if p > 1.0 {
            return Err(Error::param(
                "rocks.density",
                density,
                "too dense for the rock size: density * cell^2 must be <= 1 (cell: the power of \
                 two at least 4 * max_radius)",
            ));
        }
        Ok(RockField {
            density,
            min_radius,
            max_radius,
            darkness,
            seed,
            cell,
            cell_log2,
            threshold: (p * (1u64 << 32) as f64) as u64,
        })
    }

    /// No rocks at all.
    pub fn empty() -> Self {
        RockField {
            density: 0.0,
            min_radius: 0.01,
            max_radius: 0.01,
            darkness: 0.35,
            seed: 0,
            cell: 0.0625,
            cell_log2: -4,
            threshold: 0,
        }
    }

    /// The same field with another seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Side of the square cells (m): the smallest power of two at least `4 * max_radius`;
    /// every rock lies wholly inside its cell.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// `log2` of [`RockField::cell_size`].
    pub fn cell_log2(&self) -> i32 {
        self.cell_log2
    }

    /// Whether there can be any rock at all.
    pub fn is_empty(&self) -> bool {
        self.threshold == 0
    }

    /// The rock of cell `(i, j)` (cell `i` spans `[i * cell, (i + 1) * cell)` in x), if any.
    #[inline]
    pub fn rock_in_cell(&self, i: i64, j: i64) -> Option<Rock> {
        let h = hash2(self.seed, i, j);
        if (h & 0xffff_ffff) >= self.threshold {
            return None;
        }
        let h2 = crate::hash::mix64(h);
        let r = self.min_radius + (self.max_radius - self.min_radius) * unit_f64(h2);
        let free = self.cell - 2.0 * r;
        let ux = ((h >> 32) & 0xffff) as f64 / 65536.0;
        let uy = (h >> 48) as f64 / 65536.0;
        Some(Rock {
            x: i as f64 * self.cell + r + free * ux,
            y: j as f64 * self.cell + r + free * uy,
            radius: r,
        })
    }

    /// Whether the point `(x, y)` lies on a rock.
    #[inline]
    pub fn on_rock(&self, x: f64, y: f64) -> bool {
        if self.threshold == 0 {
            return false;
        }
        let i = (x / self.cell).floor() as i64;
        let j = (y / self.cell).floor() as i64;
        match self.rock_in_cell(i, j) {
            Some(r) => {
                let dx = x - r.x;
                let dy = y - r.y;
                dx * dx + dy * dy <= r.radius * r.radius
            }
            None => false,
        }
    }

    /// Every rock whose cell meets the rectangle `[x0, x1] x [y0, y1]`.
    pub fn rocks_in(&self, x0: f64, x1: f64, y0: f64, y1: f64) -> impl Iterator<Item = Rock> + '_ {
        let (i0, i1) = (
            (x0 / self.cell).floor() as i64,
            (x1 / self.cell).floor() as i64,
        );
        let (j0, j1) = (
            (y0 / self.cell).floor() as i64,
            (y1 / self.cell).floor() as i64,
        );
        (i0..=i1).flat_map(move |i| (j0..=j1).filter_map(move |j| self.rock_in_cell(i, j)))
    }
}

/// A terrain course: zones along x, rocks, and where the rover starts.
#[derive(Debug, Clone, PartialEq)]
pub struct Course {
    /// Short name (e.g. `solid-then-dune`).
    pub name: String,
    /// One line about it.
    pub description: String,
    /// Where the rover starts (m along x).
    pub start_x: f64,
    zones: Vec<Zone>,
    /// The rocks.
    pub rocks: RockField,
}

/// The built-in courses: `(name, TOML)`.
pub const BUILTIN: [(&str, &str); 3] = [
    (
        "tile-obstacle",
        include_str!("../courses/tile-obstacle.toml"),
    ),
    ("sand", include_str!("../courses/sand.toml")),
    (
        "solid-then-dune",
        include_str!("../courses/solid-then-dune.toml"),
    ),
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CourseFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    start_x: f64,
    #[serde(default)]
    rocks: Option<RocksFile>,
    zones: Vec<ZoneFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RocksFile {
    density: Option<f64>,
    min_radius: Option<f64>,
    max_radius: Option<f64>,
    darkness: Option<f64>,
    seed: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ZoneFile {
    kind: String,
    length: f64,
    height: Option<f64>,
    efficiency: Option<f64>,
    sinkage: Option<f64>,
    leg_efficiency: Option<f64>,
    level: Option<u8>,
    rocks: Option<bool>,
}

impl Course {
    /// Parses and validates a course from TOML (see the module docs for the format).
    pub fn from_toml(text: &str) -> Result<Self> {
        let file: CourseFile = toml::from_str(text).map_err(|e| Error::CourseToml {
            course: peek_name(text),
            reason: e.message().to_string(),
        })?;
        let name = file.name.clone();
        let bad = |reason: String| Error::Course {
            course: name.clone(),
            reason,
        };
        if file.name.trim().is_empty() {
            return Err(bad("`name` must not be empty".into()));
        }
        if !file.start_x.is_finite() {
            return Err(bad(format!("`start_x` = {} must be finite", file.start_x)));
        }
        if file.zones.is_empty() {
            return Err(bad("a course needs at least one [[zones]] entry".into()));
        }
        let mut zones = Vec::with_capacity(file.zones.len());
        let mut x = 0.0;
        for (i, z) in file.zones.iter().enumerate() {
            let at = |what: String| bad(format!("zone {i} (`{}`): {what}", z.kind));
            if !(z.length.is_finite() && z.length > 0.0) {
                return Err(at(format!(
                    "`length` = {} must be finite and > 0",
                    z.length
                )));
            }
            let kind = match (z.kind.as_str(), z.height) {
                ("tile", None) => ZoneKind::Tile,
                ("solid", None) => ZoneKind::Solid,
                ("loose_sand", None) => ZoneKind::LooseSand,
                ("dune", Some(height)) => ZoneKind::Dune { height },
                ("obstacle", Some(height)) => ZoneKind::Obstacle { height },
                ("tile" | "solid" | "loose_sand", Some(_)) => {
                    return Err(at("`height` applies only to dunes and obstacles".into()));
                }
                ("dune" | "obstacle", None) => {
                    return Err(at("needs a `height` in metres".into()));
                }
                (other, _) => {
                    return Err(at(format!(
                        "unknown kind `{other}` (expected tile, solid, loose_sand, dune or obstacle)"
                    )));
                }
            };
            if let ZoneKind::Dune { height } | ZoneKind::Obstacle { height } = kind
                && !(height.is_finite() && height > 0.0)
            {
                return Err(at(format!("`height` = {height} must be finite and > 0")));
            }
            let mut props = kind.default_props();
            if let Some(v) = z.efficiency {
                props.efficiency = v;
            }
            if let Some(v) = z.sinkage {
                props.sinkage = v;
            }
            if let Some(v) = z.leg_efficiency {
                props.leg_efficiency = v;
            }
            if let Some(v) = z.level {
                props.level = v;
            }
            if let Some(v) = z.rocks {
                props.rocks = v;
            }
            for (field, v) in [
                ("efficiency", props.efficiency),
                ("leg_efficiency", props.leg_efficiency),
            ] {
                if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                    return Err(at(format!("`{field}` = {v} must be in [0, 1]")));
                }
            }
            if !(props.sinkage.is_finite() && props.sinkage >= 0.0) {
                return Err(at(format!(
                    "`sinkage` = {} must be finite and >= 0",
                    props.sinkage
                )));
            }
            let end = x + z.length;
            zones.push(Zone {
                kind,
                start: x,
                end,
                props,
            });
            x = end;
        }
        let rocks = match file.rocks {
            None => RockField::new(5.0, 0.01, 0.03, 0.35, 1),
            Some(r) => RockField::new(
                r.density.unwrap_or(5.0),
                r.min_radius.unwrap_or(0.01),
                r.max_radius.unwrap_or(0.03),
                r.darkness.unwrap_or(0.35),
                r.seed.unwrap_or(1),
            ),
        }
        .map_err(|e| bad(e.to_string()))?;
        Ok(Course {
            name: file.name,
            description: file.description,
            start_x: file.start_x,
            zones,
            rocks,
        })
    }

    /// A built-in course by name: `tile-obstacle`, `sand` or `solid-then-dune`.
    pub fn builtin(name: &str) -> Result<Self> {
        let (_, text) = BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| Error::UnknownCourse(name.to_string()))?;
        Course::from_toml(text)
    }

    /// A course of one kind of ground only, `length` metres long (handy in tests).
    pub fn uniform(name: &str, kind: ZoneKind, length: f64) -> Result<Self> {
        Course::from_zones(name, &[(kind, length)])
    }

    /// The long run's course (`examples/long_run.rs`): `rounds` times solid ground (1 m), a
    /// dune (8 cm high, 12 cm long), tiled floor (1.2 m) and an obstacle (5 cm high, 10 cm
    /// long), then 2 m of solid ground; 2.42 m a round. Refused for 0 rounds.
    ///
    /// ```
    /// let course = rover_sim::course::Course::long_run(60).unwrap();
    /// assert_eq!(course.zones().len(), 4 * 60 + 1);
    /// ```
    pub fn long_run(rounds: usize) -> Result<Self> {
        let round = [
            (ZoneKind::Solid, 1.0),
            (ZoneKind::Dune { height: 0.08 }, 0.12),
            (ZoneKind::Tile, 1.2),
            (ZoneKind::Obstacle { height: 0.05 }, 0.1),
        ];
        if rounds == 0 {
            return Err(Error::Course {
                course: "long-run".into(),
                reason: "a course needs at least one round".into(),
            });
        }
        let mut zones: Vec<_> = round.iter().copied().cycle().take(4 * rounds).collect();
        zones.push((ZoneKind::Solid, 2.0));
        Course::from_zones("long-run", &zones)
    }

    /// A course from `(kind, length)` pairs with the kinds' default properties, the default rocks
    /// and the start at x = 0. Refused if there are no zones, or a length or height is not
    /// finite and positive.
    pub fn from_zones(name: &str, zones: &[(ZoneKind, f64)]) -> Result<Self> {
        let bad = |reason: String| Error::Course {
            course: name.to_string(),
            reason,
        };
        if zones.is_empty() {
            return Err(bad("a course needs at least one zone".into()));
        }
        let mut out = Vec::with_capacity(zones.len());
        let mut x = 0.0;
        for (i, &(kind, length)) in zones.iter().enumerate() {
            if !(length.is_finite() && length > 0.0) {
                return Err(bad(format!(
                    "zone {i}: length {length} must be finite and > 0"
                )));
            }
            if let ZoneKind::Dune { height } | ZoneKind::Obstacle { height } = kind
                && !(height.is_finite() && height > 0.0)
            {
                return Err(bad(format!(
                    "zone {i}: height {height} must be finite and > 0"
                )));
            }
            out.push(Zone {
                kind,
                start: x,
                end: x + length,
                props: kind.default_props(),
            });
            x += length;
        }
        Ok(Course {
            name: name.to_string(),
            description: String::new(),
            start_x: 0.0,
            zones: out,
            rocks: RockField::new(5.0, 0.01, 0.03, 0.35, 1)?,
        })
    }

    /// The zones, contiguous and in order from x = 0 (never empty).
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// The same course with its rocks placed by another seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.rocks = self.rocks.with_seed(seed);
        self
    }

    /// Where the last zone ends (m).
    pub fn end_x(&self) -> f64 {
        self.zones.last().map_or(0.0, |z| z.end)
    }

    /// Index of the zone under `x` (the first zone before it, the last one past the end).
    #[inline]
    pub fn zone_index(&self, x: f64) -> usize {
        // Few zones: a linear scan beats a binary search.
        let last = self.zones.len().saturating_sub(1);
        self.zones.iter().position(|z| x < z.end).unwrap_or(last)
    }

    /// The zone under `x` (the first zone before it, the last one past the end).
    pub fn zone_at(&self, x: f64) -> &Zone {
        let i = self.zone_index(x);
        // Every constructor refuses an empty zone list, so `zones[i]` exists.
        &self.zones[i]
    }

    /// The first dune or obstacle that starts at or after `x`, if any.
    pub fn next_barrier(&self, x: f64) -> Option<&Zone> {
        self.zones
            .iter()
            .find(|z| z.kind.stalls_wheels() && z.end > x)
    }
}

/// The `name = "..."` of a TOML text, for error messages when it does not parse.
fn peek_name(text: &str) -> String {
    text.lines()
        .find_map(|l| {
            let l = l.trim();
            let rest = l.strip_prefix("name")?.trim_start().strip_prefix('=')?;
            Some(rest.trim().trim_matches('"').to_string())
        })
        .unwrap_or_else(|| "<unnamed>".to_string())
}
