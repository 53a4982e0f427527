//! Scenario families: a base scenario plus distributions of the path, the
//! obstacles and the plant's parameters, and a reproducible generator.
//!
//! A family file is TOML (every field is documented in
//! `scenarios/families/README.md`). Sample `i` of a family is drawn from its
//! own random stream, ChaCha8 seeded with the family's `seed` on stream `i`,
//! so the same seed gives the same scenarios on every platform and a shard
//! of a sweep draws exactly the samples the whole sweep would. Each draw
//! becomes scenario TOML and goes through [`Scenario::from_str`]: a draw
//! that the scenario checks refuse (an obstacle on the arm at the start pose,
//! a path out of reach) or that starts closer to an obstacle than
//! `start_clearance` is drawn again, and the reason counted.
//!
//! ```
//! use robot_arm::family::Family;
//!
//! let family = Family::from_str(
//!     r#"
//!     name = "demo"
//!     seed = 7
//!     [base]
//!     name = "demo"
//!     [base.path]
//!     kind = "polyline"
//!     closed = true
//!     points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]
//!     speed = 0.04
//!     [obstacles]
//!     count = [1, 2]
//!     radius = [0.03, 0.06]
//!     placement = "path"
//!     offset = [0.0, 0.02]
//!     "#,
//!     "demo.toml",
//! )?;
//! let a = family.sample(3)?;
//! let b = family.sample(3)?;
//! assert_eq!(a.scenario, b.scenario);
//! assert!((1..=2).contains(&a.scenario.obstacles.len()));
//! # Ok::<(), robot_arm::Error>(())
//! ```

use std::collections::BTreeMap;

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal, StandardNormal, Uniform};
use serde::Deserialize;

use crate::error::Error;
use crate::geometry::min_clearance;
use crate::scenario::Scenario;

/// A real-valued distribution of a family field: a number (always that
/// value), `[lo, hi]` (uniform), or `{ normal = [mean, sd], range = [lo, hi] }`
/// (a normal distribution truncated to the range, by drawing again).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Spread {
    /// Always this value.
    Fixed(f64),
    /// Uniform on `[lo, hi]`.
    Uniform([f64; 2]),
    /// Normal with `[mean, sd]`, truncated to `range`.
    Normal {
        /// Mean and standard deviation.
        normal: [f64; 2],
        /// The values kept, `[lo, hi]`.
        range: [f64; 2],
    },
}

impl Spread {
    /// The smallest and largest value a draw can take.
    pub fn bounds(&self) -> (f64, f64) {
        match *self {
            Spread::Fixed(v) => (v, v),
            Spread::Uniform([lo, hi])
            | Spread::Normal {
                range: [lo, hi], ..
            } => (lo, hi),
        }
    }

    fn check(&self, ck: &FamilyChecker<'_>, field: &str) -> Result<(), Error> {
        let (lo, hi) = self.bounds();
        if !(lo.is_finite() && hi.is_finite()) || lo > hi {
            return Err(ck.err(
                field,
                format!("[{lo}, {hi}]: the bounds must be finite with lo <= hi"),
            ));
        }
        if let Spread::Normal {
            normal: [mean, sd], ..
        } = *self
            && !(mean.is_finite() && sd.is_finite() && sd >= 0.0)
        {
            return Err(ck.err(
                field,
                format!("normal = [{mean}, {sd}]: the mean must be finite, the standard deviation non-negative"),
            ));
        }
        Ok(())
    }

    /// One draw (of a spread checked when its family was loaded).
    fn draw(&self, rng: &mut impl Rng) -> f64 {
        match *self {
            Spread::Fixed(v) => v,
            Spread::Uniform([lo, hi]) => {
                if lo == hi {
                    lo
                } else {
                    Uniform::new_inclusive(lo, hi)
                        .expect("checked when loaded")
                        .sample(rng)
                }
            }
            Spread::Normal {
                normal: [mean, sd],
                range: [lo, hi],
            } => {
                let normal = Normal::new(mean, sd).expect("checked when loaded");
                // Truncation by drawing again; a range far in the tail ends
                // at its nearest bound after 64 draws.
                for _ in 0..64 {
                    let v = normal.sample(rng);
                    if (lo..=hi).contains(&v) {
                        return v;
                    }
                }
                mean.clamp(lo, hi)
            }
        }
    }
}

/// An integer distribution: a number, or `[lo, hi]` (uniform, inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum CountSpread {
    /// Always this count.
    Fixed(usize),
    /// Uniform on `lo..=hi`.
    Uniform([usize; 2]),
}

impl CountSpread {
    /// The smallest and largest count.
    pub fn bounds(&self) -> (usize, usize) {
        match *self {
            CountSpread::Fixed(n) => (n, n),
            CountSpread::Uniform([lo, hi]) => (lo, hi),
        }
    }

    fn draw(&self, rng: &mut impl Rng) -> usize {
        let (lo, hi) = self.bounds();
        if lo == hi {
            lo
        } else {
            Uniform::new_inclusive(lo, hi)
                .expect("checked when loaded")
                .sample(rng)
        }
    }
}

/// The path shapes a family draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PathShape {
    /// The base scenario's own path.
    Base,
    /// A closed rectangle in a plane `x = centre_x`, corners in the paper's
    /// order (bottom left, bottom right, top right, top left, seen from the
    /// arm), starting at the bottom left.
    Rectangle,
    /// A circle in a plane `x = centre_x`, starting at its lowest point.
    Circle,
}

/// Where a family puts obstacle centres.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// The base scenario's own obstacles (the other obstacle fields unused).
    Base,
    /// At a point of the path (drawn by its time on the path, `along`),
    /// moved by `offset` in a uniformly random direction; a moving obstacle
    /// is there when the reference is.
    Path,
    /// Uniformly in the box `box_min`..`box_max`.
    Box,
}

fn default_kinds() -> Vec<PathShape> {
    vec![PathShape::Base]
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPathSpec {
    #[serde(default = "default_kinds")]
    kinds: Vec<PathShape>,
    centre_x: Option<Spread>,
    centre_y: Option<Spread>,
    centre_z: Option<Spread>,
    width: Option<Spread>,
    height: Option<Spread>,
    radius: Option<Spread>,
    speed: Option<Spread>,
}

impl Default for RawPathSpec {
    fn default() -> Self {
        Self {
            kinds: default_kinds(),
            centre_x: None,
            centre_y: None,
            centre_z: None,
            width: None,
            height: None,
            radius: None,
            speed: None,
        }
    }
}

fn default_placement() -> Placement {
    Placement::Base
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacleSpec {
    #[serde(default = "default_placement")]
    placement: Placement,
    count: Option<CountSpread>,
    radius: Option<Spread>,
    offset: Option<Spread>,
    along: Option<[f64; 2]>,
    box_min: Option<[f64; 3]>,
    box_max: Option<[f64; 3]>,
    speed: Option<Spread>,
}

impl Default for RawObstacleSpec {
    fn default() -> Self {
        Self {
            placement: Placement::Base,
            count: None,
            radius: None,
            offset: None,
            along: None,
            box_min: None,
            box_max: None,
            speed: None,
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlantSpec {
    mass_scale: Option<Spread>,
    friction_scale: Option<Spread>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum RawBase {
    File(String),
    Inline(toml::Table),
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFamily {
    name: String,
    seed: u64,
    #[serde(default)]
    description: String,
    base: RawBase,
    #[serde(default)]
    path: RawPathSpec,
    #[serde(default)]
    obstacles: RawObstacleSpec,
    #[serde(default)]
    plant: RawPlantSpec,
    start_clearance: Option<f64>,
    max_draws: Option<usize>,
}

struct FamilyChecker<'a> {
    file: &'a str,
}

impl FamilyChecker<'_> {
    fn err(&self, field: impl Into<String>, problem: impl Into<String>) -> Error {
        Error::Family {
            file: self.file.to_string(),
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// The path distribution of a family (`[path]`), with its defaults filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct PathSpec {
    /// The shapes drawn from, uniformly.
    pub kinds: Vec<PathShape>,
    /// The plane's `x`, m (default 0.6).
    pub centre_x: Spread,
    /// The centre's `y`, m (default 0).
    pub centre_y: Spread,
    /// The centre's `z`, m (default 0.4).
    pub centre_z: Spread,
    /// A rectangle's width along `y`, m (default 0.6).
    pub width: Spread,
    /// A rectangle's height along `z`, m (default 0.4).
    pub height: Spread,
    /// A circle's radius, m (default 0.2).
    pub radius: Spread,
    /// The reference's speed, m/s (default 0.04).
    pub speed: Spread,
}

/// The obstacle distribution of a family (`[obstacles]`).
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleSpec {
    /// Where centres go.
    pub placement: Placement,
    /// How many obstacles (default 1).
    pub count: CountSpread,
    /// Their radius, m (default 0.05).
    pub radius: Spread,
    /// `Path` placement: the centre's distance from the path point, m
    /// (default 0).
    pub offset: Spread,
    /// `Path` placement: the path point's time as fractions of the path's
    /// duration (default `[0.1, 0.95]`, keeping obstacles off the start).
    pub along: [f64; 2],
    /// `Box` placement: the box's corners, m.
    pub bounds: Option<([f64; 3], [f64; 3])>,
    /// The obstacles' speed, m/s, in a uniformly random direction (default 0).
    pub speed: Spread,
}

/// The plant's distribution (`[plant]`): model mismatch as factors on the
/// prediction model's parameters, one draw per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantSpec {
    /// Factor on every link mass (default 1).
    pub mass_scale: Spread,
    /// Factor on the viscous and the Coulomb friction (default 1).
    pub friction_scale: Spread,
}

/// A scenario family, validated.
#[derive(Clone, Debug)]
pub struct Family {
    /// The family's name (scenario `i` is named `NAME-iiii`).
    pub name: String,
    /// Where it was loaded from.
    pub source: String,
    /// A line about the family.
    pub description: String,
    /// The seed of every sample's random stream.
    pub seed: u64,
    path: PathSpec,
    obstacles: ObstacleSpec,
    plant: PlantSpec,
    /// The smallest clearance at the start pose a draw may have, m
    /// (default 0.05).
    pub start_clearance: f64,
    /// Draws per sample before giving up (default 200).
    pub max_draws: usize,
    base: toml::Table,
    base_source: String,
}

/// One scenario drawn from a family.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Its index in the family.
    pub index: usize,
    /// The scenario, validated.
    pub scenario: Scenario,
    /// Its scenario TOML (loads into the same scenario).
    pub toml: String,
    /// The model mismatch: the largest `|factor - 1|` of the plant's
    /// factors (0 without a `[plant]` spread).
    pub mismatch: f64,
    /// Draws refused before this one, by reason.
    pub rejected: BTreeMap<String, usize>,
}

/// A deterministic slice of a sweep: the samples `i` with `i % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This slice, `0 <= index < count`.
    pub index: usize,
    /// The number of slices.
    pub count: usize,
}

impl Shard {
    /// The whole sample.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` (`0 <= K < N`), as in a job array's task index.
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| format!("shard `{text}`: expected K/N, for example 0/4"))?;
        let index: usize = k
            .trim()
            .parse()
            .map_err(|e| format!("shard `{text}`: K: {e}"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|e| format!("shard `{text}`: N: {e}"))?;
        if count == 0 || index >= count {
            return Err(format!("shard `{text}`: need 0 <= K < N"));
        }
        Ok(Shard { index, count })
    }

    /// Whether sample `i` belongs to this slice.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// This slice's sample indices among `0..samples`.
    pub fn indices(&self, samples: usize) -> impl Iterator<Item = usize> + use<> {
        (self.index..samples).step_by(self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Family {
    /// Loads and validates a family file; a `base = "FILE"` is relative to
    /// the family file's directory.
    ///
    /// # Errors
    /// [`Error::Io`] when a file cannot be read, [`Error::TooLarge`] when it
    /// is above [`crate::input::MAX_SCENARIO_BYTES`] (checked before
    /// reading); as [`Family::from_str`].
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, Error> {
        let (text, file) = crate::scenario::read_text(path.as_ref(), "scenario family")?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates a family from TOML text; `file` names it in
    /// messages and locates a base scenario file.
    ///
    /// # Errors
    /// [`Error::Parse`] for invalid TOML or an unknown key,
    /// [`Error::Family`] naming the field for an impossible distribution, and
    /// the base scenario's own errors.
    pub fn from_str(text: &str, file: &str) -> Result<Self, Error> {
        let raw: RawFamily = toml::from_str(text).map_err(|source| Error::Parse {
            file: file.to_string(),
            source,
        })?;
        let ck = FamilyChecker { file };
        if raw.name.trim().is_empty() {
            return Err(ck.err("name", "must not be empty"));
        }
        let (base, base_source) = match raw.base {
            RawBase::File(name) => {
                let dir = std::path::Path::new(file)
                    .parent()
                    .unwrap_or(std::path::Path::new(""));
                let path = dir.join(&name);
                let shown = path.display().to_string();
                let (text, _) = crate::scenario::read_text(&path, "scenario")?;
                let table: toml::Table = toml::from_str(&text).map_err(|source| Error::Parse {
                    file: shown.clone(),
                    source,
                })?;
                (table, shown)
            }
            RawBase::Inline(table) => (table, format!("{file} [base]")),
        };
        // The base must be a valid scenario on its own.
        let text = toml::to_string(&base).map_err(|e| ck.err("base", e.to_string()))?;
        Scenario::from_str(&text, &base_source)?;

        let p = raw.path;
        if p.kinds.is_empty() {
            return Err(ck.err("path.kinds", "empty: give at least one path kind"));
        }
        let path = PathSpec {
            kinds: p.kinds,
            centre_x: p.centre_x.unwrap_or(Spread::Fixed(0.6)),
            centre_y: p.centre_y.unwrap_or(Spread::Fixed(0.0)),
            centre_z: p.centre_z.unwrap_or(Spread::Fixed(0.4)),
            width: p.width.unwrap_or(Spread::Fixed(0.6)),
            height: p.height.unwrap_or(Spread::Fixed(0.4)),
            radius: p.radius.unwrap_or(Spread::Fixed(0.2)),
            speed: p.speed.unwrap_or(Spread::Fixed(0.04)),
        };
        for (field, s) in [
            ("path.centre_x", &path.centre_x),
            ("path.centre_y", &path.centre_y),
            ("path.centre_z", &path.centre_z),
        ] {
            s.check(&ck, field)?;
        }
        for (field, s) in [
            ("path.width", &path.width),
            ("path.height", &path.height),
            ("path.radius", &path.radius),
            ("path.speed", &path.speed),
        ] {
            s.check(&ck, field)?;
            positive_spread(&ck, field, s)?;
        }

        let o = raw.obstacles;
        let bounds = match (o.box_min, o.box_max) {
            (Some(lo), Some(hi)) => {
                if lo.iter().chain(&hi).any(|v| !v.is_finite())
                    || lo.iter().zip(&hi).any(|(a, b)| a > b)
                {
                    return Err(ck.err(
                        "obstacles.box_min",
                        format!(
                            "{lo:?} .. {hi:?}: the box needs finite corners with box_min <= box_max"
                        ),
                    ));
                }
                Some((lo, hi))
            }
            (None, None) => None,
            _ => {
                return Err(ck.err(
                    "obstacles.box_min",
                    "give both box_min and box_max, or neither",
                ));
            }
        };
        if o.placement == Placement::Box && bounds.is_none() {
            return Err(ck.err(
                "obstacles.placement",
                "\"box\" needs obstacles.box_min and obstacles.box_max",
            ));
        }
        let obstacles = ObstacleSpec {
            placement: o.placement,
            count: o.count.unwrap_or(CountSpread::Fixed(1)),
            radius: o.radius.unwrap_or(Spread::Fixed(0.05)),
            offset: o.offset.unwrap_or(Spread::Fixed(0.0)),
            along: o.along.unwrap_or([0.1, 0.95]),
            bounds,
            speed: o.speed.unwrap_or(Spread::Fixed(0.0)),
        };
        let (lo, hi) = obstacles.count.bounds();
        if lo > hi {
            return Err(ck.err("obstacles.count", format!("[{lo}, {hi}]: need lo <= hi")));
        }
        obstacles.radius.check(&ck, "obstacles.radius")?;
        positive_spread(&ck, "obstacles.radius", &obstacles.radius)?;
        for (field, s) in [
            ("obstacles.offset", &obstacles.offset),
            ("obstacles.speed", &obstacles.speed),
        ] {
            s.check(&ck, field)?;
            if s.bounds().0 < 0.0 {
                return Err(ck.err(field, "must not be negative"));
            }
        }
        let [a0, a1] = obstacles.along;
        if !(0.0..=1.0).contains(&a0) || !(0.0..=1.0).contains(&a1) || a0 > a1 {
            return Err(ck.err(
                "obstacles.along",
                format!("[{a0}, {a1}]: fractions of the path's duration, 0 <= lo <= hi <= 1"),
            ));
        }

        let plant = PlantSpec {
            mass_scale: raw.plant.mass_scale.unwrap_or(Spread::Fixed(1.0)),
            friction_scale: raw.plant.friction_scale.unwrap_or(Spread::Fixed(1.0)),
        };
        for (field, s) in [
            ("plant.mass_scale", &plant.mass_scale),
            ("plant.friction_scale", &plant.friction_scale),
        ] {
            s.check(&ck, field)?;
            positive_spread(&ck, field, s)?;
        }
        let start_clearance = raw.start_clearance.unwrap_or(0.05);
        if !(start_clearance.is_finite() && start_clearance >= 0.0) {
            return Err(ck.err(
                "start_clearance",
                format!("{start_clearance}: must be non-negative and finite"),
            ));
        }
        let max_draws = raw.max_draws.unwrap_or(200);
        if max_draws == 0 {
            return Err(ck.err("max_draws", "0: at least one draw"));
        }
        Ok(Family {
            name: raw.name,
            source: file.to_string(),
            description: raw.description,
            seed: raw.seed,
            path,
            obstacles,
            plant,
            start_clearance,
            max_draws,
            base,
            base_source,
        })
    }

    /// The path's distribution.
    pub fn path(&self) -> &PathSpec {
        &self.path
    }

    /// The obstacles' distribution.
    pub fn obstacles(&self) -> &ObstacleSpec {
        &self.obstacles
    }

    /// The plant's distribution.
    pub fn plant(&self) -> &PlantSpec {
        &self.plant
    }

    /// Where the base scenario came from.
    pub fn base_source(&self) -> &str {
        &self.base_source
    }

    /// The random stream of sample `index`: ChaCha8 seeded with the
    /// family's seed, on stream `index`.
    pub fn rng(&self, index: usize) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index as u64);
        rng
    }

    /// Sample `index`: the first draw of its stream that makes a valid
    /// scenario clear of obstacles at the start.
    ///
    /// # Errors
    /// [`Error::Family`] when `max_draws` draws in a row are refused (with
    /// the reasons counted).
    pub fn sample(&self, index: usize) -> Result<Sample, Error> {
        let mut rng = self.rng(index);
        let mut rejected = BTreeMap::new();
        for _ in 0..self.max_draws {
            match self.draw(index, &mut rng) {
                Ok((scenario, toml, mismatch)) => {
                    return Ok(Sample {
                        index,
                        scenario,
                        toml,
                        mismatch,
                        rejected,
                    });
                }
                Err(reason) => *rejected.entry(reason).or_insert(0) += 1,
            }
        }
        Err(Error::Family {
            file: self.source.clone(),
            field: format!("sample {index}"),
            problem: format!(
                "no valid scenario in {} draws; refused: {}",
                self.max_draws,
                format_reasons(&rejected)
            ),
        })
    }

    /// The samples `0..samples` that belong to `shard`, in index order.
    ///
    /// # Errors
    /// As [`Family::sample`].
    pub fn samples(&self, samples: usize, shard: Shard) -> Result<Vec<Sample>, Error> {
        shard.indices(samples).map(|i| self.sample(i)).collect()
    }

    /// One draw: scenario, its TOML, its mismatch; or the reason it was
    /// refused.
    fn draw(&self, index: usize, rng: &mut ChaCha8Rng) -> Result<(Scenario, String, f64), String> {
        let mut table = self.base.clone();
        let name = format!("{}-{index:04}", self.name);
        table.insert("name".into(), toml::Value::String(name.clone()));
        let kind = self.path.kinds[if self.path.kinds.len() == 1 {
            0
        } else {
            Uniform::new(0, self.path.kinds.len())
                .expect("non-empty")
                .sample(rng)
        }];
        if kind != PathShape::Base {
            table.insert("path".into(), toml::Value::Table(self.draw_path(kind, rng)));
            // A new path needs its own start pose and duration.
            table.remove("start");
            if let Some(toml::Value::Table(sim)) = table.get_mut("simulation") {
                sim.remove("duration");
            }
        }
        // The path alone, checked, locates the obstacles.
        let mut bare = table.clone();
        if self.obstacles.placement != Placement::Base {
            bare.remove("obstacles");
        }
        let file = format!("{}#{index}", self.source);
        let text = toml::to_string(&bare).map_err(|e| e.to_string())?;
        let path_only = Scenario::from_str(&text, &file).map_err(reason)?;
        if self.obstacles.placement != Placement::Base {
            let obstacles = self.draw_obstacles(&path_only, rng);
            table.insert("obstacles".into(), toml::Value::Array(obstacles));
        }
        let mass = self.plant.mass_scale.draw(rng);
        let friction = self.plant.friction_scale.draw(rng);
        let robot = &path_only.robot;
        let plant = table
            .entry("plant")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(plant) = plant {
            if mass != 1.0 {
                plant.insert(
                    "link_masses".into(),
                    floats(robot.link_masses.iter().map(|m| m * mass)),
                );
            }
            if friction != 1.0 {
                plant.insert(
                    "viscous_friction".into(),
                    toml::Value::Float(robot.viscous_friction * friction),
                );
                plant.insert(
                    "coulomb_friction".into(),
                    toml::Value::Float(robot.coulomb_friction * friction),
                );
            }
        }
        let text = toml::to_string(&table).map_err(|e| e.to_string())?;
        let scenario = Scenario::from_str(&text, &file).map_err(reason)?;
        let q0 = scenario.start_q;
        if let Some(c) = min_clearance(&scenario.plant, &q0, &scenario.obstacles, 0.0)
            && c.distance < self.start_clearance
        {
            return Err("start clearance below start_clearance".into());
        }
        let mismatch = (mass - 1.0).abs().max((friction - 1.0).abs());
        Ok((scenario, text, mismatch))
    }

    fn draw_path(&self, kind: PathShape, rng: &mut ChaCha8Rng) -> toml::Table {
        let s = &self.path;
        let (x, y, z) = (
            s.centre_x.draw(rng),
            s.centre_y.draw(rng),
            s.centre_z.draw(rng),
        );
        let speed = s.speed.draw(rng);
        let mut t = toml::Table::new();
        match kind {
            PathShape::Rectangle => {
                let (w, h) = (s.width.draw(rng) / 2.0, s.height.draw(rng) / 2.0);
                t.insert("kind".into(), "polyline".into());
                t.insert("closed".into(), true.into());
                t.insert(
                    "points".into(),
                    toml::Value::Array(
                        [
                            [x, y - w, z - h],
                            [x, y + w, z - h],
                            [x, y + w, z + h],
                            [x, y - w, z + h],
                        ]
                        .into_iter()
                        .map(|p| floats(p.into_iter()))
                        .collect(),
                    ),
                );
            }
            PathShape::Circle => {
                t.insert("kind".into(), "circle".into());
                t.insert("centre".into(), floats([x, y, z].into_iter()));
                t.insert("radius".into(), toml::Value::Float(s.radius.draw(rng)));
                t.insert("normal".into(), floats([1.0, 0.0, 0.0].into_iter()));
                t.insert("start_angle_deg".into(), toml::Value::Float(-90.0));
            }
            PathShape::Base => unreachable!("the base's path is kept"),
        }
        t.insert("speed".into(), toml::Value::Float(speed));
        t
    }

    fn draw_obstacles(&self, scenario: &Scenario, rng: &mut ChaCha8Rng) -> Vec<toml::Value> {
        let o = &self.obstacles;
        let n = o.count.draw(rng);
        let duration = scenario.path.duration();
        (0..n)
            .map(|_| {
                let radius = o.radius.draw(rng);
                let speed = o.speed.draw(rng);
                let velocity = unit_vector(rng) * speed;
                let centre = match o.placement {
                    Placement::Path => {
                        let [a0, a1] = o.along;
                        let f = if a0 == a1 {
                            a0
                        } else {
                            Uniform::new_inclusive(a0, a1)
                                .expect("checked when loaded")
                                .sample(rng)
                        };
                        let t = f * duration;
                        let offset = o.offset.draw(rng);
                        let at = scenario.path.reference(t) + unit_vector(rng) * offset;
                        // Where it starts so that it is at `at` when the
                        // reference is.
                        at - velocity * t
                    }
                    Placement::Box => {
                        let (lo, hi) = o.bounds.expect("checked when loaded");
                        Vector3::from_fn(|i, _| {
                            if lo[i] == hi[i] {
                                lo[i]
                            } else {
                                Uniform::new_inclusive(lo[i], hi[i])
                                    .expect("checked when loaded")
                                    .sample(rng)
                            }
                        })
                    }
                    Placement::Base => unreachable!("the base's obstacles are kept"),
                };
                let mut t = toml::Table::new();
                t.insert("center".into(), floats(centre.iter().copied()));
                t.insert("radius".into(), toml::Value::Float(radius));
                if speed != 0.0 {
                    t.insert("velocity".into(), floats(velocity.iter().copied()));
                }
                toml::Value::Table(t)
            })
            .collect()
    }
}

fn positive_spread(ck: &FamilyChecker<'_>, field: &str, s: &Spread) -> Result<(), Error> {
    if s.bounds().0 <= 0.0 {
        Err(ck.err(field, "every value must be positive"))
    } else {
        Ok(())
    }
}

/// A uniformly random direction (a normalised standard normal 3-vector).
fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
        let n: f64 = v.norm();
        if n > 1e-9 {
            return v / n;
        }
    }
}

fn floats(values: impl Iterator<Item = f64>) -> toml::Value {
    toml::Value::Array(values.map(toml::Value::Float).collect())
}

/// The reason a draw was refused: the scenario error's field with indices
/// removed (`obstacles[2]` counts as `obstacles[]`), or its kind.
fn reason(e: Error) -> String {
    match e {
        Error::Scenario { field, .. } => {
            let mut out = String::new();
            let mut skip = false;
            for c in field.chars() {
                match c {
                    '[' => {
                        skip = true;
                        out.push('[');
                    }
                    ']' => {
                        skip = false;
                        out.push(']');
                    }
                    _ if !skip => out.push(c),
                    _ => {}
                }
            }
            out
        }
        other => other.to_string(),
    }
}

/// `reason: count` pairs, comma separated.
pub fn format_reasons(reasons: &BTreeMap<String, usize>) -> String {
    if reasons.is_empty() {
        return "none".into();
    }
    reasons
        .iter()
        .map(|(r, n)| format!("{r}: {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}
