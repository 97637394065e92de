//! The world file format (TOML; mm and degrees; unknown keys are an error).
//!
//! ```toml
//! name = "four_boxes"
//! size_mm = [800.0, 800.0]                 # map extent, origin at the lower-left corner
//! start = { pose = [400.0, 400.0, 90.0] }  # x, y, heading in degrees CCW from +x
//! [[wall]]                                  # a thick segment
//! from = [20.0, 20.0]
//! to = [780.0, 20.0]
//! thickness_mm = 10.0                       # optional, default 10
//! material = "wood"                         # optional, default wood (reflectivity 1.0)
//! [[rect]]
//! center = [250.0, 250.0]
//! size = [100.0, 60.0]
//! angle_deg = 0.0                           # optional
//! [[circle]]
//! center = [600.0, 300.0]
//! radius_mm = 25.0
//! [materials]                               # optional: name = reflectivity relative to wood
//! polystyrene = 2.4
//! ```

#[cfg(feature = "world-files")]
use std::collections::BTreeMap;

#[cfg(feature = "world-files")]
use serde::{Deserialize, Deserializer};
#[cfg(feature = "world-files")]
use toml::Spanned;

/// A list of exactly `N` numbers (`[x, y]`, `[x, y, heading]`): more or fewer is an
/// error naming the count, not silently cut.
#[cfg(feature = "world-files")]
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Exact<const N: usize>(pub [f64; N]);

#[cfg(feature = "world-files")]
impl<'de, const N: usize> Deserialize<'de> for Exact<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let what = format!("{N} numbers");
        <[f64; N]>::try_from(v.as_slice())
            .map(Exact)
            .map_err(|_| serde::de::Error::invalid_length(v.len(), &what.as_str()))
    }
}

/// Default wall thickness, mm.
pub const DEFAULT_WALL_THICKNESS_MM: f64 = 10.0;
/// Built-in materials: name, reflectivity relative to wood. Polystyrene's value (1.7) is
/// our choice, set so that the simulator's sensor 5 at 40 mm reads about Table II's
/// 706.5 where wood reads about 290 (README, the simulator).
pub const BUILTIN_MATERIALS: [(&str, f64); 2] = [("wood", 1.0), ("polystyrene", 1.7)];

#[cfg(feature = "world-files")]
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WorldFile {
    pub name: Option<String>,
    pub size_mm: Spanned<Exact<2>>,
    pub start: Spanned<StartSpec>,
    #[serde(default)]
    pub wall: Vec<Spanned<WallSpec>>,
    #[serde(default)]
    pub rect: Vec<Spanned<RectSpec>>,
    #[serde(default)]
    pub circle: Vec<Spanned<CircleSpec>>,
    #[serde(default)]
    pub materials: BTreeMap<String, Spanned<f64>>,
}

#[cfg(feature = "world-files")]
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StartSpec {
    pub pose: Exact<3>,
}

#[cfg(feature = "world-files")]
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WallSpec {
    pub from: Exact<2>,
    pub to: Exact<2>,
    pub thickness_mm: Option<f64>,
    pub material: Option<String>,
}

#[cfg(feature = "world-files")]
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RectSpec {
    pub center: Exact<2>,
    pub size: Exact<2>,
    pub angle_deg: Option<f64>,
    pub material: Option<String>,
}

#[cfg(feature = "world-files")]
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CircleSpec {
    pub center: Exact<2>,
    pub radius_mm: f64,
    pub material: Option<String>,
}

#[cfg(feature = "world-files")]
pub(crate) use crate::error::line_of;

/// The field a TOML/serde error message talks about, if it names one.
pub(crate) fn field_of(message: &str, text: &str, span: Option<std::ops::Range<usize>>) -> String {
    for pat in ["unknown field `", "missing field `", "duplicate field `"] {
        if let Some(i) = message.find(pat) {
            let rest = &message[i + pat.len()..];
            if let Some(j) = rest.find('`') {
                return rest[..j].to_string();
            }
        }
    }
    // Otherwise the key on the error's line, if the line is `key = value`.
    if let Some(span) = span {
        let start = text[..span.start.min(text.len())]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        let line = text[start..].lines().next().unwrap_or("");
        if let Some((k, _)) = line.split_once('=') {
            let k = k.trim();
            if !k.is_empty() && !k.starts_with('[') {
                return k.to_string();
            }
        }
        let l = line.trim();
        if l.starts_with('[') {
            return l.trim_matches(|c| c == '[' || c == ']').to_string();
        }
    }
    "(document)".to_string()
}
