//! One typed map request for every front end: [`MapSpec`].
//!
//! `gridfuse map`/`fuse` (command-line flags), a batch manifest's variants and the
//! service's request bodies (JSON keys) all describe a map the same way. Each front
//! end turns its own form into a [`MapKeys`] (the flat, typed keys, each parsed by the
//! one parser of [`SpecKey::parse_into`]), [`MapKeys::spec`] checks them and builds a
//! [`MapSpec`], and [`MapSpec::plan`] resolves it against a run: the stops to fuse,
//! the grid and the world — the same way whichever front end asked. A message names the
//! offending key in the caller's own words ([`Vocabulary`]): `--clamp-belief` on the
//! command line, `` `clamp_belief` `` in a manifest or a request.
//!
//! A new map option is a [`SpecKey`], a [`MapKeys`] field and a [`MapSpec`] field; the
//! front ends get it from there (the CLI flag from `MapArgs`, the JSON key from
//! [`MapKeys::from_json`]).

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde_json::{json, Map, Value};

use crate::fusion::{FusionRule, PriorMode};
use crate::ism::analytic::AnalyticIsm;
use crate::ism::model_file::{Model, BUILTIN_MODELS};
use crate::ism::{IsmKind, SensorModel};
use crate::limits;
use crate::pipeline::backend::BackendChoice;
use crate::pipeline::extent::{MapExtent, MapGrid, StopsOutside, AUTO_MARGIN_MM};
use crate::pipeline::map_job::{json_f32, select_stops, MapOptions, SelectedStops};
use crate::pipeline::refinement::{needs_refinement, refine_if_needed, Refinement};
use crate::pipeline::stop_selection::select_stops_for;
use crate::pipeline::stop_selection::{
    PoseSource, RepeatPolicy, RepeatRule, SaturationPolicy, StopPolicy,
};
use crate::refine::Scorer;
use crate::robot_description::{RobotDescription, DEFAULT_ROBOT};
use crate::runlog::RunLog;
use crate::world::World;
use crate::{Error, Result};

/// `fusion`: one rule, or `all` (the paper's four plus Bayes with its plain prior).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FusionChoice {
    /// One rule (pim-power's k comes from `pim_k`).
    Rule(FusionRule),
    /// The four rules, plus Bayes with the plain prior when the prior is the model's.
    All,
}

impl FusionChoice {
    /// The option value: a rule's name or `all`.
    pub fn name(self) -> &'static str {
        match self {
            FusionChoice::Rule(r) => r.name(),
            FusionChoice::All => "all",
        }
    }
}

impl FromStr for FusionChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        if s == "all" {
            Ok(FusionChoice::All)
        } else {
            s.parse().map(FusionChoice::Rule)
        }
    }
}

/// `repeats`: skip stops that repeat a fused one (the default) or fuse every stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RepeatChoice {
    /// Skip repeats by the rule (`repeat_mm`, `repeat_deg`, `repeat_counts`).
    #[default]
    Skip,
    /// Fuse every stop (the paper's figures).
    Fuse,
}

/// The inverse sensor model a map is made with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SensorSpec {
    /// The learned network: a model file or `builtin:NAME`; `None` is the shipped
    /// default (`builtin:default`).
    Network(Option<PathBuf>),
    /// The analytic baseline from the calibration curve (runs on the CPU).
    Analytic,
}

/// Which part of the world the map covers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExtentSpec {
    /// The world's extent, its lower-left corner at `origin_mm` (default 0,0), when a
    /// world is known; without one, the run's poses grown by R and a margin (the map
    /// follows the run; `origin_mm` is then refused).
    Auto {
        /// The lower-left corner, mm.
        origin_mm: Option<[f32; 2]>,
    },
    /// `cols` × `rows` cells from `origin_mm`.
    Size {
        /// Columns (along x).
        cols: usize,
        /// Rows (along y).
        rows: usize,
        /// The lower-left corner, mm.
        origin_mm: [f32; 2],
    },
    /// A rectangle of the world, covered at the cell size.
    Extent(MapExtent),
}

/// One key of a map request. Its JSON name is [`SpecKey::key`]; its flag
/// [`SpecKey::flag`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecKey {
    /// `fusion`
    Fusion,
    /// `pim_k`
    PimK,
    /// `prior`
    Prior,
    /// `eps`
    Eps,
    /// `clamp_belief`
    ClampBelief,
    /// `saturation`
    Saturation,
    /// `repeats`
    Repeats,
    /// `repeat_mm`
    RepeatMm,
    /// `repeat_deg`
    RepeatDeg,
    /// `repeat_counts`
    RepeatCounts,
    /// `poses`
    Poses,
    /// `ism`
    Ism,
    /// `model`
    Model,
    /// `cell_mm`
    CellMm,
    /// `size`
    Size,
    /// `origin_mm`
    OriginMm,
    /// `extent_mm`
    ExtentMm,
    /// `max_memory`
    MaxMemory,
    /// `backend`
    Backend,
}

/// The vocabulary a message is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vocabulary {
    /// Command-line flags: `--clamp-belief`.
    Flags,
    /// Manifest and request keys: `` `clamp_belief` ``.
    Keys,
}

impl SpecKey {
    /// The keys a batch variant or a service request may set: all but `backend`
    /// (the batch's or the server's own).
    pub const REQUEST: [SpecKey; 18] = [
        SpecKey::Fusion,
        SpecKey::PimK,
        SpecKey::Prior,
        SpecKey::Eps,
        SpecKey::ClampBelief,
        SpecKey::Saturation,
        SpecKey::Repeats,
        SpecKey::RepeatMm,
        SpecKey::RepeatDeg,
        SpecKey::RepeatCounts,
        SpecKey::Poses,
        SpecKey::Ism,
        SpecKey::Model,
        SpecKey::CellMm,
        SpecKey::Size,
        SpecKey::OriginMm,
        SpecKey::ExtentMm,
        SpecKey::MaxMemory,
    ];

    /// Every key, in the order of the documentation: the request keys and `backend`.
    pub const ALL: [SpecKey; 19] = {
        let mut all = [SpecKey::Backend; 19];
        let mut i = 0;
        while i < SpecKey::REQUEST.len() {
            all[i] = SpecKey::REQUEST[i];
            i += 1;
        }
        all
    };

    /// The JSON key: `clamp_belief`.
    pub fn key(self) -> &'static str {
        match self {
            SpecKey::Fusion => "fusion",
            SpecKey::PimK => "pim_k",
            SpecKey::Prior => "prior",
            SpecKey::Eps => "eps",
            SpecKey::ClampBelief => "clamp_belief",
            SpecKey::Saturation => "saturation",
            SpecKey::Repeats => "repeats",
            SpecKey::RepeatMm => "repeat_mm",
            SpecKey::RepeatDeg => "repeat_deg",
            SpecKey::RepeatCounts => "repeat_counts",
            SpecKey::Poses => "poses",
            SpecKey::Ism => "ism",
            SpecKey::Model => "model",
            SpecKey::CellMm => "cell_mm",
            SpecKey::Size => "size",
            SpecKey::OriginMm => "origin_mm",
            SpecKey::ExtentMm => "extent_mm",
            SpecKey::MaxMemory => "max_memory",
            SpecKey::Backend => "backend",
        }
    }

    /// The command-line flag: `--clamp-belief`.
    pub fn flag(self) -> String {
        format!("--{}", self.key().replace('_', "-"))
    }

    /// The key of a JSON name.
    pub fn from_key(k: &str) -> Option<SpecKey> {
        SpecKey::ALL.into_iter().find(|s| s.key() == k)
    }

    /// The key in `vocabulary`.
    pub fn name(self, vocabulary: Vocabulary) -> String {
        match vocabulary {
            Vocabulary::Flags => self.flag(),
            Vocabulary::Keys => format!("`{}`", self.key()),
        }
    }

    /// Parses one value written as text (a flag's value; a JSON string, number or
    /// array of numbers joined by `,` or, for `size`, `x`) into `keys`.
    pub fn parse_into(self, keys: &mut MapKeys, text: &str) -> std::result::Result<(), String> {
        let f32_of = limits::parse_finite_f32;
        match self {
            SpecKey::Fusion => keys.fusion = Some(parse_fusion(text)?),
            SpecKey::PimK => keys.pim_k = Some(f32_of(text)?),
            SpecKey::Prior => keys.prior = Some(parse_prior(text)?),
            SpecKey::Eps => keys.eps = Some(f32_of(text)?),
            SpecKey::ClampBelief => keys.clamp_belief = Some(parse_pair(text)?),
            SpecKey::Saturation => keys.saturation = Some(parse_saturation(text)?),
            SpecKey::Repeats => keys.repeats = Some(parse_repeats(text)?),
            SpecKey::RepeatMm => keys.repeat_mm = Some(f32_of(text)?),
            SpecKey::RepeatDeg => keys.repeat_deg = Some(f32_of(text)?),
            SpecKey::RepeatCounts => keys.repeat_counts = Some(f32_of(text)?),
            SpecKey::Poses => keys.poses = Some(text.parse()?),
            SpecKey::Ism => keys.ism = Some(text.parse()?),
            SpecKey::Model => keys.model = Some(PathBuf::from(text)),
            SpecKey::CellMm => keys.cell_mm = Some(limits::parse_cell_mm(text)?),
            SpecKey::Size => keys.size = Some(parse_size(text)?),
            SpecKey::OriginMm => keys.origin_mm = Some(parse_origin(text)?),
            SpecKey::ExtentMm => keys.extent_mm = Some(parse_extent(text)?),
            SpecKey::MaxMemory => keys.max_memory = Some(limits::parse_bytes(text)?),
            SpecKey::Backend => keys.backend = Some(text.parse()?),
        }
        Ok(())
    }
}

/// A message written with flags (`--clamp-belief`), in `vocabulary`.
pub fn in_vocabulary(msg: &str, vocabulary: Vocabulary) -> String {
    if vocabulary == Vocabulary::Flags {
        return msg.to_string();
    }
    let mut out = msg.to_string();
    // Longest first, so that `--repeat-mm` is not taken for `--repeats`' prefix.
    let mut keys = SpecKey::ALL.to_vec();
    keys.sort_by_key(|k| std::cmp::Reverse(k.key().len()));
    for k in keys {
        out = out.replace(&k.flag(), &k.name(Vocabulary::Keys));
    }
    out
}

/// A refused map request: the key at fault and why (the message written with flags;
/// [`SpecError::render`] gives it in the caller's words).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError {
    /// The offending key as the caller wrote it (`clamp_belief`; an unknown key as is).
    pub key: String,
    /// Why, naming keys as flags.
    pub message: String,
}

impl SpecError {
    fn new(key: SpecKey, message: impl Into<String>) -> SpecError {
        SpecError {
            key: key.key().to_string(),
            message: message.into(),
        }
    }

    /// The message in `vocabulary`.
    pub fn render(&self, vocabulary: Vocabulary) -> String {
        in_vocabulary(&self.message, vocabulary)
    }
}

impl std::fmt::Display for SpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl From<SpecError> for Error {
    fn from(e: SpecError) -> Error {
        Error::Usage(e.message)
    }
}

/// `fusion`: a rule's name or `all`.
pub fn parse_fusion(s: &str) -> std::result::Result<FusionChoice, String> {
    s.parse()
}

/// `prior`: `model` or `none`.
pub fn parse_prior(s: &str) -> std::result::Result<PriorMode, String> {
    match s {
        "model" => Ok(PriorMode::Model),
        "none" => Ok(PriorMode::None),
        o => Err(format!("unknown prior {o:?} (model, none)")),
    }
}

/// `saturation`: `skip` or `keep`.
pub fn parse_saturation(s: &str) -> std::result::Result<SaturationPolicy, String> {
    match s {
        "skip" => Ok(SaturationPolicy::Skip),
        "keep" => Ok(SaturationPolicy::Keep),
        o => Err(format!("unknown saturation policy {o:?} (skip, keep)")),
    }
}

/// `repeats`: `skip` or `fuse`.
pub fn parse_repeats(s: &str) -> std::result::Result<RepeatChoice, String> {
    match s {
        "skip" => Ok(RepeatChoice::Skip),
        "fuse" => Ok(RepeatChoice::Fuse),
        o => Err(format!("unknown repeat policy {o:?} (skip, fuse)")),
    }
}

/// Two numbers `A,B` (`clamp_belief`: MIN,MAX).
pub fn parse_pair(s: &str) -> std::result::Result<(f32, f32), String> {
    let bad = || format!("expected two numbers separated by ',', got {s:?}");
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let num = |v: &str| limits::parse_finite_f32(v.trim()).map_err(|_| bad());
    Ok((num(a)?, num(b)?))
}

/// `origin_mm`: `X,Y` (finite and within ±[`limits::MAX_COORD_MM`], checked by
/// [`MapKeys::spec`]).
pub fn parse_origin(s: &str) -> std::result::Result<[f32; 2], String> {
    let bad = || format!("expected two numbers X,Y separated by ',', got {s:?}");
    let (x, y) = s.split_once(',').ok_or_else(bad)?;
    let num = |v: &str| v.trim().parse::<f32>().map_err(|_| bad());
    Ok([num(x)?, num(y)?])
}

/// A number as written in a message (`nan`, `inf` in lower case, as typed).
fn num_text(v: f32) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v}")
    }
}

/// `size`: `COLSxROWS` (e.g. `800x800`), positive cell counts.
pub fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let n = crate::constants::MAP_CELLS;
    let (c, r) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected COLSxROWS, e.g. {n}x{n}"))?;
    let parse = |v: &str, what: &str| -> std::result::Result<usize, String> {
        match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("{s:?}: {what} {v:?} is not a positive integer")),
        }
    };
    Ok((parse(c, "COLS")?, parse(r, "ROWS")?))
}

/// `extent_mm`: `X0,Y0,X1,Y1`.
pub fn parse_extent(s: &str) -> std::result::Result<MapExtent, String> {
    MapExtent::parse(s).map_err(|e| {
        let m = e.to_string();
        m.strip_prefix("--extent-mm: ").unwrap_or(&m).to_string()
    })
}

/// The keys of a map request, each typed and optional (absent: the default). What the
/// command line's flags, a manifest variant and a request body all parse into;
/// [`MapKeys::spec`] checks them together.
#[derive(Debug, Clone, Default, PartialEq)]
#[allow(missing_docs)] // each field is the key of its name (docs/FORMATS.md, `gridfuse map --help`)
pub struct MapKeys {
    pub fusion: Option<FusionChoice>,
    pub pim_k: Option<f32>,
    pub prior: Option<PriorMode>,
    pub eps: Option<f32>,
    pub clamp_belief: Option<(f32, f32)>,
    pub saturation: Option<SaturationPolicy>,
    pub repeats: Option<RepeatChoice>,
    pub repeat_mm: Option<f32>,
    pub repeat_deg: Option<f32>,
    pub repeat_counts: Option<f32>,
    pub poses: Option<PoseSource>,
    pub ism: Option<IsmKind>,
    pub model: Option<PathBuf>,
    pub cell_mm: Option<f32>,
    pub size: Option<(usize, usize)>,
    pub origin_mm: Option<[f32; 2]>,
    pub extent_mm: Option<MapExtent>,
    pub max_memory: Option<u64>,
    pub backend: Option<BackendChoice>,
}

/// A JSON value as the text a flag would take: strings as they are, numbers in their
/// shortest form, arrays of numbers joined (`x` for `size`, `,` otherwise).
fn json_text(key: SpecKey, v: &Value) -> std::result::Result<String, String> {
    match v {
        Value::String(s) => Ok(s.clone()),
        Value::Number(n) => Ok(n.to_string()),
        Value::Array(items) => {
            let parts: Vec<String> = items
                .iter()
                .map(|x| match x {
                    Value::Number(n) => Ok(n.to_string()),
                    _ => Err(format!("expected an array of numbers, got {v}")),
                })
                .collect::<std::result::Result<_, _>>()?;
            Ok(parts.join(if key == SpecKey::Size { "x" } else { "," }))
        }
        _ => Err(format!("expected a string, a number or an array, got {v}")),
    }
}

impl MapKeys {
    /// Reads the keys of a JSON object (a manifest variant, a request body): only
    /// `allowed` keys, `skip`ped ones left to the caller, `null` meaning the default.
    /// `model` goes through `model_path` (a manifest resolves paths from its folder; a
    /// service accepts built-in names only).
    pub fn from_json(
        obj: &Map<String, Value>,
        allowed: &[SpecKey],
        skip: &[&str],
        model_path: &dyn Fn(&str) -> std::result::Result<PathBuf, String>,
    ) -> std::result::Result<MapKeys, SpecError> {
        let mut keys = MapKeys::default();
        for (k, v) in obj {
            if skip.contains(&k.as_str()) {
                continue;
            }
            let Some(key) = SpecKey::from_key(k).filter(|s| allowed.contains(s)) else {
                let mut known: Vec<&str> = allowed.iter().map(|s| s.key()).collect();
                known.extend(skip);
                return Err(SpecError {
                    key: k.clone(),
                    message: format!("unknown key {k:?} (known: {})", known.join(", ")),
                });
            };
            if v.is_null() {
                continue;
            }
            let text = json_text(key, v).map_err(|m| SpecError::new(key, m))?;
            let text = if key == SpecKey::Model {
                model_path(&text)
                    .map_err(|m| SpecError::new(key, m))?
                    .display()
                    .to_string()
            } else {
                text
            };
            key.parse_into(&mut keys, &text).map_err(|m| {
                SpecError::new(key, format!("{}: invalid value {text:?}: {m}", key.flag()))
            })?;
        }
        Ok(keys)
    }

    /// Checks the keys together and builds the request: every check that needs no
    /// world and no run (the grid of a map that follows the run is checked by
    /// [`MapSpec::plan`]).
    pub fn spec(&self) -> std::result::Result<MapSpec, SpecError> {
        let d = MapSpec::default();
        let pim_k = self.pim_k.unwrap_or(d.pim_k);
        let (k_lo, k_hi) = limits::PIM_K_RANGE;
        if !(pim_k.is_finite() && (k_lo..=k_hi).contains(&pim_k)) {
            return Err(SpecError::new(
                SpecKey::PimK,
                format!(
                    "--pim-k must be in [{k_lo}, {k_hi}] (a fixed range: beyond it J-sums leave f32's range), got {}",
                    limits::num32(pim_k)
                ),
            ));
        }
        let eps = self.eps.unwrap_or(d.eps);
        let (e_lo, e_hi) = limits::EPS_RANGE;
        if !(eps >= e_lo && eps < e_hi) {
            return Err(SpecError::new(
                SpecKey::Eps,
                format!(
                    "--eps must be in [{}, {e_hi}), got {}",
                    limits::num32(e_lo),
                    limits::num32(eps)
                ),
            ));
        }
        if let Some((lo, hi)) = self.clamp_belief {
            let e = limits::EPS_RANGE.0;
            if !(e <= lo && lo < 0.5 && 0.5 < hi && hi <= 1.0 - e) {
                return Err(SpecError::new(
                    SpecKey::ClampBelief,
                    format!(
                        "--clamp-belief needs {e} <= MIN < 0.5 < MAX <= 1 - {e}, got {lo},{hi}"
                    ),
                ));
            }
        }
        let cell_mm = self.cell_mm.unwrap_or(d.cell_mm);
        if !(cell_mm.is_finite() && cell_mm > 0.0 && cell_mm <= limits::MAX_CELL_MM) {
            return Err(SpecError::new(
                SpecKey::CellMm,
                format!(
                    "--cell-mm must be positive and at most {} mm, got {cell_mm}",
                    limits::MAX_CELL_MM
                ),
            ));
        }
        let rule = RepeatRule::default();
        let mut repeat_rule = RepeatRule {
            mm: self.repeat_mm.unwrap_or(rule.mm),
            deg: self.repeat_deg.unwrap_or(rule.deg),
            counts: self.repeat_counts.unwrap_or(rule.counts),
            ..rule
        };
        for (key, v) in [
            (SpecKey::RepeatMm, &mut repeat_rule.mm),
            (SpecKey::RepeatDeg, &mut repeat_rule.deg),
            (SpecKey::RepeatCounts, &mut repeat_rule.counts),
        ] {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(SpecError::new(
                    key,
                    format!("{} must be >= 0, got {v}", key.flag()),
                ));
            }
        }
        if let Some([x, y]) = self.origin_mm {
            let m = limits::MAX_COORD_MM as f32;
            if !(x.is_finite() && y.is_finite() && x.abs() <= m && y.abs() <= m) {
                return Err(SpecError::new(
                    SpecKey::OriginMm,
                    format!(
                        "--origin-mm must be two finite numbers within ±{m:e} mm, got {},{}",
                        num_text(x),
                        num_text(y)
                    ),
                ));
            }
        }
        let extent = match (self.extent_mm, self.size, self.origin_mm) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                let other = if self.size.is_some() {
                    SpecKey::Size
                } else {
                    SpecKey::OriginMm
                };
                return Err(SpecError::new(
                    SpecKey::ExtentMm,
                    format!(
                        "--extent-mm gives the whole extent: it does not go with {}",
                        other.flag()
                    ),
                ));
            }
            (Some(e), None, None) => {
                e.grid(
                    cell_mm,
                    &format!("--extent-mm {} at --cell-mm {cell_mm}", extent_text(&e)),
                )
                .map_err(|e| SpecError::new(SpecKey::ExtentMm, e.to_string()))?;
                ExtentSpec::Extent(e)
            }
            (None, Some((cols, rows)), origin) => {
                limits::check_map_cells(&format!("--size {cols}x{rows}"), cols, rows)
                    .map_err(|e| SpecError::new(SpecKey::Size, e.to_string()))?;
                ExtentSpec::Size {
                    cols,
                    rows,
                    origin_mm: origin.unwrap_or([0.0, 0.0]),
                }
            }
            (None, None, origin_mm) => ExtentSpec::Auto { origin_mm },
        };
        let ism = self.ism.unwrap_or_default();
        let default_model = format!("builtin:{}", BUILTIN_MODELS[0].0);
        let sensor = match (ism, &self.model) {
            // The default model by name is the default model: one key, one cache entry.
            (IsmKind::Network, Some(m)) if m.as_os_str() == default_model.as_str() => {
                SensorSpec::Network(None)
            }
            (IsmKind::Network, m) => SensorSpec::Network(m.clone()),
            (IsmKind::Analytic, None) => SensorSpec::Analytic,
            (IsmKind::Analytic, Some(_)) => {
                return Err(SpecError::new(
                    SpecKey::Model,
                    "--model is a network file: it does not go with --ism analytic",
                ))
            }
        };
        let backend = self.backend.unwrap_or_default();
        if sensor == SensorSpec::Analytic && backend == BackendChoice::Gpu {
            return Err(SpecError::new(
                SpecKey::Backend,
                "--ism analytic runs on the CPU only: it does not go with --backend gpu (use --backend auto or cpu)",
            ));
        }
        Ok(MapSpec {
            fusion: self.fusion.unwrap_or(d.fusion),
            pim_k,
            prior: self.prior.unwrap_or(d.prior),
            eps,
            clamp_belief: self.clamp_belief,
            saturation: self.saturation.unwrap_or(d.saturation),
            repeats: self.repeats.unwrap_or(d.repeats),
            repeat_rule,
            poses: self.poses.unwrap_or(d.poses),
            sensor,
            cell_mm,
            extent,
            max_memory_bytes: self.max_memory.unwrap_or(d.max_memory_bytes),
            backend,
        })
    }
}

fn extent_text(e: &MapExtent) -> String {
    format!(
        "{},{},{},{}",
        e.min_mm[0], e.min_mm[1], e.max_mm[0], e.max_mm[1]
    )
}

/// A checked map request: how to build a map of a run, whichever front end asked.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSpec {
    /// The rule, or all of them.
    pub fusion: FusionChoice,
    /// pim-power's exponent k.
    pub pim_k: f32,
    /// Each update adds J(p) − J(p0) (`Model`) or J(p) as is (`None`, the paper's).
    pub prior: PriorMode,
    /// Input clamp ε: network outputs are clamped to [ε, 1 − ε].
    pub eps: f32,
    /// Belief clamp (probabilities MIN, MAX) after every update.
    pub clamp_belief: Option<(f32, f32)>,
    /// Stops with a saturated reading.
    pub saturation: SaturationPolicy,
    /// Stops that repeat a fused one.
    pub repeats: RepeatChoice,
    /// The repeat rule's bounds (used with [`RepeatChoice::Skip`]).
    pub repeat_rule: RepeatRule,
    /// The pose each stop is fused at.
    pub poses: PoseSource,
    /// The inverse sensor model.
    pub sensor: SensorSpec,
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// The map's extent.
    pub extent: ExtentSpec,
    /// Memory the job may plan to use, bytes.
    pub max_memory_bytes: u64,
    /// Where to fuse (front ends that choose it per request).
    pub backend: BackendChoice,
}

impl Default for MapSpec {
    fn default() -> Self {
        MapSpec {
            fusion: FusionChoice::Rule(FusionRule::Bayes),
            pim_k: 2.0,
            prior: PriorMode::Model,
            eps: crate::constants::FUSION_EPS,
            clamp_belief: None,
            saturation: SaturationPolicy::Skip,
            repeats: RepeatChoice::Skip,
            repeat_rule: RepeatRule::default(),
            poses: PoseSource::Odometry,
            sensor: SensorSpec::Network(None),
            cell_mm: crate::constants::MAP_CELL_MM,
            extent: ExtentSpec::Auto { origin_mm: None },
            max_memory_bytes: limits::DEFAULT_MAX_MEMORY,
            backend: BackendChoice::Auto,
        }
    }
}

impl MapSpec {
    /// The model file a network request names (`None`: the default, or analytic).
    pub fn model_file(&self) -> Option<&Path> {
        match &self.sensor {
            SensorSpec::Network(m) => m.as_deref(),
            SensorSpec::Analytic => None,
        }
    }

    /// Which model the request maps with, as one string: requests with the same key
    /// share a loaded model.
    pub fn model_key(&self) -> String {
        self.model_source()
    }

    /// Loads the inverse sensor model: the network from its file or the shipped
    /// default, or the analytic baseline.
    pub fn load_model(&self) -> Result<SensorModel> {
        match &self.sensor {
            SensorSpec::Network(m) => {
                Ok(SensorModel::Learned(Model::load_or_default(m.as_deref())?))
            }
            SensorSpec::Analytic => Ok(SensorModel::Analytic(AnalyticIsm::default_model())),
        }
    }

    /// Loads the inverse sensor model for a log of robot `robot` (its name): without
    /// a model file, the built-in model for that robot (`builtin:default` for the
    /// Khepera, `builtin:epuck` for the e-puck); the analytic model on that robot's
    /// curves. A model trained for another robot is refused.
    pub fn load_model_for(&self, robot: &str) -> Result<SensorModel> {
        let model = match &self.sensor {
            SensorSpec::Network(None) if robot != DEFAULT_ROBOT => {
                let name = builtin_model_for(robot)?;
                SensorModel::Learned(Model::builtin(name)?)
            }
            SensorSpec::Network(m) => SensorModel::Learned(Model::load_or_default(m.as_deref())?),
            SensorSpec::Analytic if robot != DEFAULT_ROBOT => {
                let d = RobotDescription::builtin(robot).map_err(|_| {
                    Error::Usage(format!(
                        "the analytic model needs a built-in robot, and {robot:?} is not one: map with a model trained for it (`model`)"
                    ))
                })?;
                SensorModel::Analytic(AnalyticIsm::for_robot(&d))
            }
            SensorSpec::Analytic => SensorModel::Analytic(AnalyticIsm::default_model()),
        };
        check_model_robot(&model, robot, &self.model_source_for(robot))?;
        Ok(model)
    }

    /// [`MapSpec::model_source`] for a log of robot `robot`.
    pub fn model_source_for(&self, robot: &str) -> String {
        match &self.sensor {
            SensorSpec::Network(None) if robot != DEFAULT_ROBOT => builtin_model_for(robot)
                .map_or_else(|_| self.model_source(), |n| format!("builtin:{n}")),
            _ => self.model_source(),
        }
    }

    /// Where the model came from, for `metrics.json`.
    pub fn model_source(&self) -> String {
        match &self.sensor {
            SensorSpec::Analytic => "analytic (calibration curve)".into(),
            SensorSpec::Network(Some(p)) => p.display().to_string(),
            // The default model by the name a request gives it, so `fuse`, batch and
            // the service write the same metrics.json.
            SensorSpec::Network(None) => format!("builtin:{}", BUILTIN_MODELS[0].0),
        }
    }

    /// How stops are selected.
    pub fn stop_policy(&self) -> StopPolicy {
        StopPolicy {
            poses: self.poses,
            saturation: self.saturation,
            repeats: match self.repeats {
                RepeatChoice::Fuse => RepeatPolicy::Fuse,
                RepeatChoice::Skip => RepeatPolicy::Skip(self.repeat_rule),
            },
        }
    }

    /// Refuses a job whose estimated memory (maps, truth raster, metrics and the
    /// `extra` bytes of its run) exceeds the request's bound, naming the size.
    pub fn check_memory(&self, o: &MapOptions, with_world: bool, extra: u64) -> Result<()> {
        let est = limits::map_job_bytes(o.cols, o.rows, o.variants.len(), with_world)
            .saturating_add(extra);
        let what = format!(
            "a {}x{} map{}",
            o.cols,
            o.rows,
            if o.variants.len() > 1 {
                format!(
                    " with {} variants (--fusion {})",
                    o.variants.len(),
                    self.fusion.name()
                )
            } else {
                String::new()
            }
        );
        limits::MemoryBudget::new(self.max_memory_bytes).check(
            &what,
            est,
            "use larger cells (--cell-mm) or a smaller --size",
        )
    }

    /// Whether the map's extent follows the run: no world, no size, no extent.
    pub fn follows_run(&self, world: Option<&World>) -> bool {
        world.is_none() && matches!(self.extent, ExtentSpec::Auto { .. })
    }

    /// The rules to map with, each with its prior.
    pub fn variants(&self) -> Vec<(FusionRule, PriorMode)> {
        match self.fusion {
            FusionChoice::All => {
                let mut v: Vec<_> = FusionRule::all(self.pim_k)
                    .into_iter()
                    .map(|r| (r, self.prior))
                    .collect();
                if self.prior == PriorMode::Model {
                    v.push((FusionRule::Bayes, PriorMode::None));
                }
                v
            }
            FusionChoice::Rule(r) => vec![(r.with_k(self.pim_k), self.prior)],
        }
    }

    /// The grid the request asks for. When the map follows the run
    /// ([`MapSpec::follows_run`]) it is a stand-in of 800x800 cells at the origin,
    /// which [`MapSpec::options_for_log`] replaces by the run's extent.
    fn grid(&self, world: Option<&World>) -> Result<MapGrid> {
        match (self.extent, world) {
            (ExtentSpec::Extent(e), _) => e.grid(
                self.cell_mm,
                &format!(
                    "--extent-mm {} at --cell-mm {}",
                    extent_text(&e),
                    self.cell_mm
                ),
            ),
            (
                ExtentSpec::Size {
                    cols,
                    rows,
                    origin_mm,
                },
                _,
            ) => Ok(MapGrid {
                cols,
                rows,
                origin_mm,
            }),
            (ExtentSpec::Auto { origin_mm }, Some(w)) => {
                let what = format!(
                    "--cell-mm {} over the world's extent {} x {} mm",
                    self.cell_mm, w.size_mm[0], w.size_mm[1]
                );
                let o = origin_mm.unwrap_or([0.0, 0.0]);
                let o = [o[0] as f64, o[1] as f64];
                MapExtent {
                    min_mm: o,
                    max_mm: [o[0] + w.size_mm[0], o[1] + w.size_mm[1]],
                }
                .grid(self.cell_mm, &what)
            }
            (ExtentSpec::Auto { origin_mm }, None) => {
                if origin_mm.is_some() {
                    return Err(Error::Usage(
                        "--origin-mm goes with --size (or give the whole extent with --extent-mm X0,Y0,X1,Y1); \
                         without them and without a world the map follows the run"
                            .into(),
                    ));
                }
                Ok(MapGrid {
                    cols: crate::constants::MAP_CELLS,
                    rows: crate::constants::MAP_CELLS,
                    origin_mm: [0.0, 0.0],
                })
            }
        }
    }

    /// The resolved options; `world` sizes the map when no size or extent is given.
    pub fn options(&self, world: Option<&World>) -> Result<MapOptions> {
        let grid = self.grid(world)?;
        let p = self.stop_policy();
        Ok(MapOptions {
            variants: self.variants(),
            eps: self.eps,
            clamp_belief: self.clamp_belief,
            saturation: p.saturation,
            poses: p.poses,
            repeats: p.repeats,
            cell_mm: self.cell_mm,
            cols: grid.cols,
            rows: grid.rows,
            origin_mm: grid.origin_mm,
        })
    }

    /// The options for mapping `log`: [`MapSpec::options`], with the extent fitted to
    /// the fused stops' poses (grown by the model's `radius_mm` and a margin) when the
    /// map follows the run. A log with no stop to fuse is an error naming `log_path`.
    pub fn options_for_log(
        &self,
        world: Option<&World>,
        log: &RunLog,
        log_path: &Path,
        radius_mm: f32,
    ) -> Result<MapOptions> {
        let mut o = self.options(world)?;
        if self.follows_run(world) {
            // Before refinement (sizing a job up front) the odometric poses stand in
            // for the refined ones; [`MapSpec::plan`] fits the refined run.
            let mut policy = o.stop_policy();
            if policy.poses == PoseSource::Refined && needs_refinement(log) {
                policy.poses = PoseSource::Odometry;
            }
            let selected = select_stops(log, &policy, log_path)?;
            check_fusable(log, &selected, log_path)?;
            let extent =
                MapExtent::around_stops(&selected.stops, radius_mm).expect("stops checked above");
            let g = extent.snapped_grid(
                self.cell_mm,
                &format!(
                    "the run's extent ({} x {} mm, its poses grown by R + {AUTO_MARGIN_MM} mm) at --cell-mm {}",
                    extent.size_mm()[0].round(),
                    extent.size_mm()[1].round(),
                    self.cell_mm
                ),
            )?;
            o.cols = g.cols;
            o.rows = g.rows;
            o.origin_mm = g.origin_mm;
        }
        Ok(o)
    }

    /// `log` resolved for mapping, as every front end does it: the options
    /// ([`MapSpec::options_for_log`]), the stops to fuse, the part of the world the
    /// map covers and the stops outside it. A log with nothing to fuse, or none of
    /// whose fused stops lies on the map, is an error naming `log_path`. With refined
    /// poses asked for and a log without them, the poses are refined first (with
    /// `scorer`, the CPU when `None`); the refined log is in [`MapPlan::refined`].
    pub fn plan(
        &self,
        world: Option<&World>,
        log: &RunLog,
        log_path: &Path,
        model: &SensorModel,
        scorer: Option<&mut dyn Scorer>,
    ) -> Result<MapPlan> {
        let radius_mm = model.radius_mm();
        // The options first: a bad one is refused before the refinement's seconds.
        self.options(world)?;
        let robot = log.robot_name(log_path)?;
        check_model_robot(model, &robot, &self.model_source_for(&robot))
            .map_err(|e| Error::invalid(log_path, e.to_string()))?;
        check_readings(log, log_path, model.robot())?;
        if log.stops.is_empty() {
            check_fusable(log, &SelectedStops::default(), log_path)?;
        }
        let refined = refine_if_needed(log, log_path, self.poses, model.robot(), scorer)?;
        let log = refined.as_ref().map_or(log, |(l, _)| l);
        let options = self.options_for_log(world, log, log_path, radius_mm)?;
        let selected = select_stops_for(
            log,
            &options.stop_policy(),
            model.robot().reading_max(),
            log_path,
        )?;
        check_fusable(log, &selected, log_path)?;
        let grid = MapGrid {
            cols: options.cols,
            rows: options.rows,
            origin_mm: options.origin_mm,
        };
        let extent = grid.extent(options.cell_mm);
        let outside = StopsOutside::count(&selected.stops, &extent, radius_mm);
        if outside.missed == outside.total {
            return Err(Error::invalid(
                log_path,
                format!(
                    "no fused stop lies on the map: {}; give an extent that covers the run (--extent-mm), or leave out the size (--size) and extent so that the map follows it",
                    outside.describe(&extent)
                ),
            ));
        }
        Ok(MapPlan {
            options,
            selected,
            extent,
            outside,
            refined,
            follows_run: self.follows_run(world),
        })
    }

    /// The request back as keys (what [`MapKeys::spec`] turns into this request).
    pub fn keys(&self) -> MapKeys {
        let (size, origin_mm, extent_mm) = match self.extent {
            ExtentSpec::Auto { origin_mm } => (None, origin_mm, None),
            ExtentSpec::Size {
                cols,
                rows,
                origin_mm,
            } => (Some((cols, rows)), Some(origin_mm), None),
            ExtentSpec::Extent(e) => (None, None, Some(e)),
        };
        MapKeys {
            fusion: Some(self.fusion),
            pim_k: Some(self.pim_k),
            prior: Some(self.prior),
            eps: Some(self.eps),
            clamp_belief: self.clamp_belief,
            saturation: Some(self.saturation),
            repeats: Some(self.repeats),
            repeat_mm: Some(self.repeat_rule.mm),
            repeat_deg: Some(self.repeat_rule.deg),
            repeat_counts: Some(self.repeat_rule.counts),
            poses: Some(self.poses),
            ism: Some(match self.sensor {
                SensorSpec::Analytic => IsmKind::Analytic,
                SensorSpec::Network(_) => IsmKind::Network,
            }),
            model: self.model_file().map(Path::to_path_buf),
            cell_mm: Some(self.cell_mm),
            size,
            origin_mm,
            extent_mm,
            max_memory: Some(self.max_memory_bytes),
            backend: Some(self.backend),
        }
    }

    /// Every request key with its value, defaults included (`max_memory` only when it
    /// is not the default: it bounds the job, it does not change the map; `backend`
    /// never): two requests that mean the same have the same form, and it reads back
    /// through [`MapKeys::from_json`] to this request.
    pub fn to_json(&self) -> Value {
        let f = json_f32;
        let k = self.keys();
        let text = |v: f32| format!("{v}");
        let mut v = json!({
            "fusion": self.fusion.name(),
            "pim_k": f(self.pim_k),
            "prior": match self.prior { PriorMode::Model => "model", PriorMode::None => "none" },
            "eps": f(self.eps),
            "clamp_belief": self.clamp_belief.map(|(a, b)| format!("{},{}", text(a), text(b))),
            "saturation": match self.saturation { SaturationPolicy::Skip => "skip", SaturationPolicy::Keep => "keep" },
            "repeats": match self.repeats { RepeatChoice::Skip => "skip", RepeatChoice::Fuse => "fuse" },
            "repeat_mm": f(self.repeat_rule.mm),
            "repeat_deg": f(self.repeat_rule.deg),
            "repeat_counts": f(self.repeat_rule.counts),
            "poses": self.poses.name(),
            "ism": k.ism.unwrap_or_default().as_str(),
            // No model is the default one: the same map, the same id. The analytic
            // model takes none.
            "model": match &self.sensor {
                SensorSpec::Analytic => Value::Null,
                SensorSpec::Network(_) => self.model_source().into(),
            },
            "cell_mm": f(self.cell_mm),
            "size": k.size.map(|(c, r)| format!("{c}x{r}")),
            "origin_mm": k.origin_mm.map(|[x, y]| format!("{},{}", text(x), text(y))),
            "extent_mm": k.extent_mm.as_ref().map(extent_text),
        });
        if self.max_memory_bytes != limits::DEFAULT_MAX_MEMORY {
            v["max_memory"] = self.max_memory_bytes.into();
        }
        v
    }
}

/// A log resolved for mapping ([`MapSpec::plan`]).
#[derive(Debug, Clone)]
pub struct MapPlan {
    /// The options, the grid fitted to the run when the map follows it.
    pub options: MapOptions,
    /// The stops to fuse.
    pub selected: SelectedStops,
    /// The part of the world the map covers, mm.
    pub extent: MapExtent,
    /// The fused stops outside the map (some, never all).
    pub outside: StopsOutside,
    /// With refined poses asked for on a log without them: the log with them, and
    /// what the refinement did.
    pub refined: Option<(RunLog, Refinement)>,
    /// Whether the map's extent follows the run (no world, size or extent).
    pub follows_run: bool,
}

impl MapPlan {
    /// The log the stops were selected from: the refined one when there is one.
    pub fn log<'a>(&'a self, read: &'a RunLog) -> &'a RunLog {
        self.refined.as_ref().map_or(read, |(l, _)| l)
    }

    /// What the refinement did, when it ran.
    pub fn refinement(&self) -> Option<&Refinement> {
        self.refined.as_ref().map(|(_, r)| r)
    }
}

/// Refuses a log with no stops, or none left to fuse after the selection.
pub fn check_fusable(log: &RunLog, selected: &SelectedStops, log_path: &Path) -> Result<()> {
    if log.stops.is_empty() {
        return Err(Error::invalid(
            log_path,
            "the log has no stops (a header line and nothing after it): nothing to map",
        ));
    }
    if selected.stops.is_empty() {
        return Err(Error::invalid(
            log_path,
            format!(
                "none of the {} stops can be fused ({} with a saturated reading, {} repeats): nothing to map \
                 (--saturation keep and --repeats fuse fuse them anyway)",
                selected.total, selected.skipped_saturated, selected.skipped_repeats
            ),
        ));
    }
    Ok(())
}

/// The built-in model for a built-in robot: `default` for the Khepera, else the
/// robot's own name.
pub fn builtin_model_for(robot: &str) -> Result<&'static str> {
    if robot == DEFAULT_ROBOT {
        return Ok(BUILTIN_MODELS[0].0);
    }
    BUILTIN_MODELS
        .iter()
        .map(|(n, _, _)| *n)
        .find(|n| *n == robot)
        .ok_or_else(|| {
            Error::Usage(format!(
                "no built-in model for robot {robot:?}: give a model trained for it (`model`; gridfuse train --robot)"
            ))
        })
}

/// A model trained for another robot than the log's is refused.
pub fn check_model_robot(model: &SensorModel, robot: &str, source: &str) -> Result<()> {
    let trained_for = &model.robot().name;
    if trained_for != robot {
        let hint = match builtin_model_for(robot) {
            Ok(n) if robot != DEFAULT_ROBOT => format!(" (builtin:{n})"),
            _ => String::new(),
        };
        return Err(Error::Usage(format!(
            "the log's robot is {robot:?} but the model {source} was trained for {trained_for:?}: map it with a model for {robot:?}{hint}"
        )));
    }
    Ok(())
}

/// Every reading within the robot's range (a log of a robot that is not built in is
/// checked here, once its description is known).
pub fn check_readings(log: &RunLog, log_path: &Path, robot: &RobotDescription) -> Result<()> {
    let max = robot.reading_max();
    for s in &log.stops {
        if let Some(v) = s.sensors.iter().find(|&&v| v > max) {
            return Err(Error::invalid(
                log_path,
                format!(
                    "stop {}: reading {v} is beyond robot {:?}'s largest reading {max}",
                    s.stop, robot.name
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(json: &str) -> std::result::Result<MapSpec, SpecError> {
        let v: Value = serde_json::from_str(json).unwrap();
        MapKeys::from_json(v.as_object().unwrap(), &SpecKey::REQUEST, &[], &|s| {
            Ok(PathBuf::from(s))
        })?
        .spec()
    }

    #[test]
    fn json_keys_parse_as_flags_do() {
        let s = keys(r#"{"fusion": "pim-power", "pim_k": 3, "clamp_belief": [0.12, 0.97], "size": [300, 200], "origin_mm": "-10,5"}"#).unwrap();
        assert_eq!(
            s.fusion,
            FusionChoice::Rule(FusionRule::PimPower { k: 2.0 })
        );
        assert_eq!(
            s.variants(),
            vec![(FusionRule::PimPower { k: 3.0 }, PriorMode::Model)]
        );
        assert_eq!(s.clamp_belief, Some((0.12, 0.97)));
        assert_eq!(
            s.extent,
            ExtentSpec::Size {
                cols: 300,
                rows: 200,
                origin_mm: [-10.0, 5.0]
            }
        );
        // The normalised form reads back to the same request.
        let back = keys(&s.to_json().to_string()).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.to_json(), s.to_json());
    }

    #[test]
    fn errors_name_the_key_in_the_callers_words() {
        for (json, key, words) in [
            (r#"{"eps": 0.7}"#, "eps", "`eps` must be in"),
            (
                r#"{"cell_mm": "big"}"#,
                "cell_mm",
                "`cell_mm`: invalid value \"big\"",
            ),
            (
                r#"{"ism": "analytic", "model": "m.json"}"#,
                "model",
                "`model` is a network file",
            ),
            (
                r#"{"extent_mm": [0, 0, 10, 10], "size": "5x5"}"#,
                "extent_mm",
                "`size`",
            ),
            (r#"{"colour": 1}"#, "colour", "unknown key \"colour\""),
            (
                r#"{"clamp_belief": [0.6, 0.9]}"#,
                "clamp_belief",
                "`clamp_belief` needs",
            ),
        ] {
            let e = keys(json).unwrap_err();
            assert_eq!(e.key, key, "{json}");
            let m = e.render(Vocabulary::Keys);
            assert!(m.contains(words) && !m.contains("--"), "{json}: {m}");
        }
        let e = keys(r#"{"repeat_mm": -1}"#).unwrap_err();
        assert_eq!(
            e.render(Vocabulary::Flags),
            "--repeat-mm must be >= 0, got -1"
        );
    }

    #[test]
    fn analytic_goes_with_the_cpu_only() {
        let k = MapKeys {
            ism: Some(IsmKind::Analytic),
            backend: Some(BackendChoice::Gpu),
            ..MapKeys::default()
        };
        assert_eq!(k.spec().unwrap_err().key, "backend");
        let k = MapKeys {
            backend: Some(BackendChoice::Auto),
            ..k
        };
        assert_eq!(k.spec().unwrap().sensor, SensorSpec::Analytic);
    }
}
