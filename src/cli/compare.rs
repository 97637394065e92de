//! `gridfuse compare DIR... --out FILE.png`: several maps side by side with a table of
//! their metrics under them; the same table is printed as Markdown on stdout.
//!
//! Each DIR holds `map.png` and `metrics.json` (as `gridfuse map` and `gridfuse fuse`
//! write them), or is a `--fusion all` folder: then its rules' subfolders are shown. `metrics.json` is read leniently: any JSON object; the fields present
//! are shown (nested objects flattened as `outer.inner`), known metrics first.

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;
use serde_json::Value;

use crate::limits;
use crate::output::figure::{self, Panel, Table};
use crate::output::grey::GreyImage;
use crate::output::markdown::{Align, MarkdownTable};
use crate::output::png;
use crate::{Error, Result};

/// The map image each folder must hold.
pub const MAP_PNG: &str = "map.png";
/// The metrics file each folder must hold.
pub const METRICS_JSON: &str = "metrics.json";

/// Fields shown first, in this order, when present (the rest follow in file order).
pub const PREFERRED_FIELDS: &[&str] = &[
    "rule",
    "prior",
    "poses",
    "accuracy",
    "roc_auc",
    "iou_occupied",
    "brier",
    "martin_moravec",
    "baron_correlation",
    "coverage",
    "stops_fused",
    "stops_skipped",
    "mean_pose_error_mm",
];

/// Draws maps side by side with a table of their metrics and prints it as Markdown.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Map folders, each with map.png and metrics.json (from `gridfuse map`/`fuse`), or a
    /// `--fusion all` folder (its rules' subfolders).
    #[arg(required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// The figure to write (PNG; written atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Size of a font pixel in the figure, image pixels (default: 1 per 200 map pixels, 1–4;
    /// at most 16).
    #[arg(long)]
    pub text_scale: Option<usize>,
    #[command(flatten)]
    pub memory: crate::limits::MemoryArg,
}

/// One folder's map and metrics, ready to show.
#[derive(Debug, Clone, PartialEq)]
pub struct MapEntry {
    /// The label: the folder's name.
    pub name: String,
    /// `map.png`.
    pub image: GreyImage,
    /// `metrics.json`'s fields as (name, shown value), in file order.
    pub fields: Vec<(String, String)>,
}

/// Runs the command: writes the figure and prints the Markdown table.
pub fn run(a: Args) -> Result<()> {
    if a.text_scale == Some(0) {
        return Err(Error::Usage("--text-scale must be at least 1".into()));
    }
    if let Some(s) = a.text_scale {
        limits::check_count("--text-scale", s as u64, limits::MAX_TEXT_SCALE as u64)?;
    }
    let dirs = expand_dirs(&a.dirs);
    let inputs: Vec<PathBuf> = dirs
        .iter()
        .flat_map(|d| [d.join(MAP_PNG), d.join(METRICS_JSON)])
        .collect();
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    crate::output::check_not_input("--out", &a.out, &refs)?;
    crate::output::check_file_target(&a.out)?;
    check_memory(&dirs, a.text_scale, a.memory.budget())?;
    let markdown = compare(&dirs, &a.out, a.text_scale)?;
    print!("{markdown}");
    Ok(())
}

/// Refuses a figure whose estimated memory (each map decoded, kept, and the figure
/// with its PNG encoding) exceeds the budget, before decoding anything.
pub fn check_memory(
    dirs: &[PathBuf],
    text_scale: Option<usize>,
    budget: limits::MemoryBudget,
) -> Result<()> {
    let mut dims = Vec::new();
    let mut labels = Vec::new();
    for d in dirs {
        let p = d.join(MAP_PNG);
        if !p.is_file() {
            // load_entry names what is missing.
            return Ok(());
        }
        dims.push(png::read_png_size(&p)?);
        labels.push(folder_name(d));
    }
    let with_labels: Vec<(usize, usize, &str)> = dims
        .iter()
        .zip(&labels)
        .map(|(&(w, h), l)| (w, h, l.as_str()))
        .collect();
    // Room for a table of up to 64 rows of 32 characters.
    let table = Table {
        row_labels: vec!["x".repeat(32); 64],
        cells: vec![vec!["x".repeat(32); 64]; dims.len()],
    };
    let (fw, fh) = figure::figure_size(&with_labels, Some(&table), text_scale);
    let px: Vec<u64> = dims.iter().map(|&(w, h)| limits::cells(w, h)).collect();
    let decode = px.iter().copied().max().unwrap_or(0).saturating_mul(10);
    let kept = px
        .iter()
        .fold(0u64, |a, &p| a.saturating_add(p.saturating_mul(2)));
    let fig = limits::bytes(&[limits::cells(fw, fh), 3]);
    let est = limits::BASE_BYTES
        .saturating_add(decode)
        .saturating_add(kept)
        .saturating_add(fig);
    let what = match text_scale {
        Some(s) => format!(
            "a {fw}x{fh} figure of {} maps (--text-scale {s})",
            dims.len()
        ),
        None => format!("a {fw}x{fh} figure of {} maps", dims.len()),
    };
    budget.check(&what, est, "compare fewer or smaller maps")
}

/// The map folders `dirs` name: each one that holds `map.png`, and in place of a folder
/// without one its subfolders that do (a `--fusion all` output: its rules in the
/// order `map` writes them, then any others by name). A folder with neither stays, so
/// that loading it names what is missing.
pub fn expand_dirs(dirs: &[PathBuf]) -> Vec<PathBuf> {
    const ORDER: [&str; 5] = [
        "bayes",
        "pim-tan",
        "pim-odds",
        "pim-power",
        "bayes-plain-prior",
    ];
    let mut out = Vec::new();
    for d in dirs {
        if d.join(MAP_PNG).is_file() || !d.is_dir() {
            out.push(d.clone());
            continue;
        }
        let mut subs: Vec<PathBuf> = fs::read_dir(d)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.join(MAP_PNG).is_file())
            .collect();
        let rank = |p: &PathBuf| {
            let n = folder_name(p);
            (ORDER.iter().position(|o| *o == n).unwrap_or(ORDER.len()), n)
        };
        subs.sort_by_key(rank);
        if subs.is_empty() {
            out.push(d.clone());
        } else {
            out.extend(subs);
        }
    }
    out
}

/// Loads every folder (see [`expand_dirs`]), writes the figure to `out` and returns
/// the Markdown table.
pub fn compare(dirs: &[PathBuf], out: &Path, text_scale: Option<usize>) -> Result<String> {
    let dirs = &expand_dirs(dirs)[..];
    if dirs.is_empty() {
        return Err(Error::Usage("compare: give at least one map folder".into()));
    }
    let mut entries = dirs
        .iter()
        .map(|d| load_entry(d))
        .collect::<Result<Vec<_>>>()?;
    disambiguate_names(&mut entries, dirs);
    let (keys, cells) = metrics_table(&entries);
    let panels: Vec<Panel> = entries
        .iter()
        .map(|e| Panel {
            label: e.name.clone(),
            image: e.image.clone(),
        })
        .collect();
    let table = Table {
        row_labels: keys.clone(),
        cells: cells.clone(),
    };
    figure::write_side_by_side(out, &panels, Some(&table), text_scale)?;
    let names: Vec<String> = entries.iter().map(|e| e.name.clone()).collect();
    Ok(markdown_table(&names, &keys, &cells))
}

/// Reads `dir/map.png` and `dir/metrics.json`; a missing file is an error naming it.
pub fn load_entry(dir: &Path) -> Result<MapEntry> {
    if !dir.exists() {
        return Err(Error::invalid(dir, "no such map folder"));
    }
    if !dir.is_dir() {
        return Err(Error::invalid(
            dir,
            "not a folder (compare expects map folders)",
        ));
    }
    let png_path = dir.join(MAP_PNG);
    let json_path = dir.join(METRICS_JSON);
    for p in [&png_path, &json_path] {
        if !p.is_file() {
            return Err(Error::invalid(
                p,
                format!(
                    "missing: each folder needs {MAP_PNG} and {METRICS_JSON} (as `gridfuse map` writes)"
                ),
            ));
        }
    }
    let image = png::read_png(&png_path)?;
    let text = limits::read_text_file(&json_path)?;
    let value: Value = serde_json::from_str(&text)
        .map_err(|e| Error::parse(&json_path, e.line(), "", e.to_string()))?;
    let Value::Object(map) = value else {
        return Err(Error::invalid(
            &json_path,
            "expected a JSON object of metrics",
        ));
    };
    let mut fields = Vec::new();
    for (k, v) in &map {
        flatten(k, v, &mut fields);
    }
    Ok(MapEntry {
        name: folder_name(dir),
        image,
        fields,
    })
}

/// The table's rows (field names: [`PREFERRED_FIELDS`] first, then the others in
/// first-seen order) and cells `[entry][row]` ("-" where an entry lacks a field).
pub fn metrics_table(entries: &[MapEntry]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut keys: Vec<String> = Vec::new();
    let mut seen = HashSet::new();
    let present = |k: &str| entries.iter().any(|e| e.fields.iter().any(|(n, _)| n == k));
    for &k in PREFERRED_FIELDS {
        if present(k) && seen.insert(k.to_string()) {
            keys.push(k.to_string());
        }
    }
    for e in entries {
        for (k, _) in &e.fields {
            if seen.insert(k.clone()) {
                keys.push(k.clone());
            }
        }
    }
    let cells = entries
        .iter()
        .map(|e| {
            keys.iter()
                .map(|k| {
                    e.fields
                        .iter()
                        .find(|(n, _)| n == k)
                        .map_or_else(|| "-".to_string(), |(_, v)| v.clone())
                })
                .collect()
        })
        .collect();
    (keys, cells)
}

/// A Markdown table: one row per metric, one column per map (right-aligned).
pub fn markdown_table(names: &[String], keys: &[String], cells: &[Vec<String>]) -> String {
    let mut header = vec!["metric".to_string()];
    header.extend(names.iter().cloned());
    let mut t = MarkdownTable::new(header);
    t.align = std::iter::once(Align::Default)
        .chain(names.iter().map(|_| Align::Right))
        .collect();
    for (r, k) in keys.iter().enumerate() {
        let mut row = vec![k.clone()];
        row.extend(
            cells
                .iter()
                .map(|col| col.get(r).cloned().unwrap_or_else(|| "-".into())),
        );
        t.rows.push(row);
    }
    t.render()
}

/// A JSON value as shown in the table: integers as is, other numbers to 4 decimals
/// (1 decimal from 1000 on), strings bare, null as "-", short arrays compact.
pub fn format_value(v: &Value) -> Option<String> {
    Some(match v {
        Value::Null => "-".to_string(),
        Value::Bool(b) => b.to_string(),
        Value::String(s) => s.clone(),
        Value::Number(n) => {
            if n.is_i64() || n.is_u64() {
                n.to_string()
            } else {
                let x = n.as_f64()?;
                if x.abs() >= 1000.0 {
                    format!("{x:.1}")
                } else {
                    format!("{x:.4}")
                }
            }
        }
        Value::Array(a) => {
            let parts: Option<Vec<String>> = a
                .iter()
                .map(|x| {
                    if x.is_array() || x.is_object() {
                        None
                    } else {
                        format_value(x)
                    }
                })
                .collect();
            let s = format!("[{}]", parts?.join(", "));
            if s.chars().count() > 32 {
                return None;
            }
            s
        }
        Value::Object(_) => return None,
    })
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                flatten(&format!("{prefix}.{k}"), x, out);
            }
        }
        _ => {
            if let Some(s) = format_value(v) {
                out.push((prefix.to_string(), s));
            }
        }
    }
}

/// The folder's own name (`runs/bayes/` → `bayes`), falling back to the path.
fn folder_name(dir: &Path) -> String {
    let named = dir.file_name().map(PathBuf::from).or_else(|| {
        fs::canonicalize(dir)
            .ok()
            .and_then(|p| p.file_name().map(PathBuf::from))
    });
    named
        .unwrap_or_else(|| dir.to_path_buf())
        .to_string_lossy()
        .into_owned()
}

/// Folders with the same name are labelled with their paths as given.
fn disambiguate_names(entries: &mut [MapEntry], dirs: &[PathBuf]) {
    let names: Vec<String> = entries.iter().map(|e| e.name.clone()).collect();
    for (i, e) in entries.iter_mut().enumerate() {
        if names.iter().filter(|n| **n == names[i]).count() > 1 {
            e.name = dirs[i].to_string_lossy().into_owned();
        }
    }
}
