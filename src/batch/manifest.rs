//! The batch manifest: the jobs of a batch and the variants to make of each
//! (docs/batch.md).
//!
//! JSON Lines (one job per line; blank lines and lines starting with `#` are
//! skipped) or TOML (a `.toml` file: one `[[job]]` table per job, its variants as
//! `[[job.variants]]`). A job is a recorded run (`log`, with an optional `world` for
//! the metrics) or a simulation (`world`, plus `gridfuse simulate`'s options: `seed`,
//! `stops`, …). A variant's keys are the `map` command's long options with `_` for
//! `-` (`fusion`, `prior`, `cell_mm`, `size`, `origin_mm`, `poses`, `model`, `ism`,
//! `clamp_belief`, `saturation`, `repeats`, …) plus `label` (its output folder's
//! name; default: its index). Every key and value is checked here, before any
//! work, with the command line's own parser, so a typo fails the batch at once
//! naming the file, line and key; what can only fail while running (a log that
//! cannot be read, a world that is invalid, a model file missing) fails that job
//! alone. Relative paths (`log`, `world`, `model`, `calibration`) are taken from the
//! manifest's folder.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};
use serde_json::{Map, Value};

use crate::cli::map_args::MapArgs;
use crate::cli::simulate::RunArgs;
use crate::{Error, Result};

/// Map options a variant may not set: the batch chooses them for every job.
const BATCH_LEVEL_MAP_OPTIONS: [&str; 2] = ["backend", "verbose"];

/// Job keys besides the simulation options.
const JOB_KEYS: [&str; 4] = ["id", "log", "world", "variants"];

/// Keys whose values are paths, taken from the manifest's folder when relative.
const PATH_KEYS: [&str; 4] = ["log", "world", "model", "calibration"];

/// `map`'s options, parsed from a variant's keys.
#[derive(Debug, Parser)]
#[command(name = "variant", no_binary_name = true)]
struct VariantParser {
    #[command(flatten)]
    map: MapArgs,
}

/// `simulate`'s run options, parsed from a simulation job's keys.
#[derive(Debug, Parser)]
#[command(name = "job", no_binary_name = true)]
struct RunParser {
    #[command(flatten)]
    run: RunArgs,
}

/// Where a job's run comes from.
#[derive(Debug, Clone)]
pub enum JobSource {
    /// A recorded run log; `world`, when given, is for the metrics.
    Log {
        /// The log file (resolved).
        log: PathBuf,
        /// The world file or `builtin:NAME` (resolved), for metrics.
        world: Option<PathBuf>,
    },
    /// A run simulated in a world (`gridfuse simulate`'s options).
    Simulate(Box<RunArgs>),
}

/// One variant of a job: the options of one `map` call.
#[derive(Debug, Clone)]
pub struct VariantSpec {
    /// Its output folder's name (the `label` key, else its index).
    pub label: String,
    /// The mapping options (`--backend` and `--verbose` unused).
    pub args: MapArgs,
}

/// One job of the manifest.
#[derive(Debug, Clone)]
pub struct JobSpec {
    /// Position in the manifest, from 0 (the order of the summary).
    pub index: usize,
    /// The job's id: its output folder's name.
    pub id: String,
    /// The manifest line (JSON Lines) or `[[job]]` header line (TOML), 1-based.
    pub line: usize,
    /// Where the run comes from.
    pub source: JobSource,
    /// The variants, at least one.
    pub variants: Vec<VariantSpec>,
    /// The job as written (keys sorted): a finished job's outputs are reused only
    /// for the same spec.
    pub spec: Value,
}

/// A parsed and checked manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// The jobs, in manifest order.
    pub jobs: Vec<JobSpec>,
}

/// Whether `s` is a safe, portable folder name: 1–100 characters of `A-Z a-z 0-9 . _ -`,
/// not starting with `.` or `-`.
pub fn is_folder_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 100
        && !s.starts_with('.')
        && !s.starts_with('-')
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

fn long_names<C: CommandFactory>() -> Vec<String> {
    C::command()
        .get_arguments()
        .filter_map(|a| a.get_long().map(str::to_string))
        .collect()
}

/// The keys a variant may have: `map`'s long options with `_`, plus `label`.
pub fn variant_keys() -> Vec<String> {
    let mut v: Vec<String> = long_names::<VariantParser>()
        .into_iter()
        .filter(|n| !BATCH_LEVEL_MAP_OPTIONS.contains(&n.as_str()))
        .map(|n| n.replace('-', "_"))
        .collect();
    v.push("label".into());
    v
}

/// The simulation keys a job may have: `simulate`'s run options with `_`.
pub fn simulation_keys() -> Vec<String> {
    long_names::<RunParser>()
        .into_iter()
        .map(|n| n.replace('-', "_"))
        .collect()
}

/// A value as one command-line argument: strings as they are, numbers in Rust's
/// shortest form, arrays of numbers joined (`x` for `size`, `,` otherwise).
fn arg_value(key: &str, v: &Value) -> std::result::Result<Option<String>, String> {
    match v {
        Value::String(s) => Ok(Some(s.clone())),
        Value::Number(n) => Ok(Some(n.to_string())),
        Value::Bool(_) => Ok(None),
        Value::Array(items) => {
            let parts: Vec<String> = items
                .iter()
                .map(|x| match x {
                    Value::Number(n) => Ok(n.to_string()),
                    _ => Err(format!("expected an array of numbers, got {v}")),
                })
                .collect::<std::result::Result<_, _>>()?;
            Ok(Some(parts.join(if key == "size" { "x" } else { "," })))
        }
        Value::Null | Value::Object(_) => Err(format!("expected a string or a number, got {v}")),
    }
}

/// Turns an object's keys into arguments for a parser of `allowed` options (keys
/// with `_`); booleans are flags. Paths are resolved against `dir`.
fn to_argv(
    obj: &Map<String, Value>,
    allowed: &[String],
    skip: &[&str],
    dir: &Path,
) -> std::result::Result<Vec<String>, (String, String)> {
    let mut argv = Vec::new();
    for (k, v) in obj {
        if skip.contains(&k.as_str()) {
            continue;
        }
        if !allowed.contains(k) {
            return Err((
                k.clone(),
                format!("unknown key (known: {})", allowed.join(", ")),
            ));
        }
        let flag = format!("--{}", k.replace('_', "-"));
        if let Value::Bool(b) = v {
            if *b {
                argv.push(flag);
            }
            continue;
        }
        let Some(mut val) = arg_value(k, v).map_err(|m| (k.clone(), m))? else {
            continue;
        };
        if PATH_KEYS.contains(&k.as_str()) {
            val = resolve(dir, &val).display().to_string();
        }
        // `--key=value` keeps values that start with '-' (origins, clamps) values.
        argv.push(format!("{flag}={val}"));
    }
    Ok(argv)
}

/// A path from the manifest: `builtin:NAME` and absolute paths as they are, relative
/// ones from `dir`.
fn resolve(dir: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if p.starts_with("builtin:") || path.is_absolute() {
        path.to_path_buf()
    } else {
        dir.join(path)
    }
}

/// The first line of a clap error, without its `error: ` prefix.
fn clap_message(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let first = text.lines().next().unwrap_or("invalid option").trim();
    first.strip_prefix("error: ").unwrap_or(first).to_string()
}

/// Parses one job object (from line `line`, position `index`).
fn parse_job(
    obj: &Map<String, Value>,
    index: usize,
    line: usize,
    path: &Path,
    dir: &Path,
) -> Result<JobSpec> {
    let err = |field: &str, msg: String| Error::parse(path, line, field, msg);
    let id = match obj.get("id") {
        Some(Value::String(s)) if s.starts_with("summary.") || s.starts_with("summary-shard-") => {
            return Err(err(
                "id",
                format!("{s:?}: names starting with summary. or summary-shard- are the summaries'"),
            ))
        }
        Some(Value::String(s)) if is_folder_name(s) => s.clone(),
        Some(Value::String(s)) => {
            return Err(err(
                "id",
                format!(
                "{s:?} is not a folder name (1-100 of A-Z a-z 0-9 . _ -, not starting with . or -)"
            ),
            ))
        }
        Some(v) => return Err(err("id", format!("expected a string, got {v}"))),
        None => return Err(err("id", "missing (every job needs an id)".into())),
    };
    let sim_keys = simulation_keys();
    for k in obj.keys() {
        if !JOB_KEYS.contains(&k.as_str()) && !sim_keys.contains(k) {
            let mut known: Vec<String> = JOB_KEYS.iter().map(|s| s.to_string()).collect();
            known.extend(sim_keys.iter().cloned());
            return Err(err(
                k,
                format!("unknown job key (known: {})", known.join(", ")),
            ));
        }
    }
    let path_of = |key: &str| -> Result<Option<PathBuf>> {
        match obj.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(resolve(dir, s))),
            Some(v) => Err(err(key, format!("expected a path string, got {v}"))),
        }
    };
    let source = match path_of("log")? {
        Some(log) => {
            if let Some(k) = obj
                .keys()
                .find(|k| sim_keys.contains(k) && k.as_str() != "world")
            {
                return Err(err(
                    k,
                    "a simulation option, but this job maps a recorded log".into(),
                ));
            }
            JobSource::Log {
                log,
                world: path_of("world")?,
            }
        }
        None => {
            if !obj.contains_key("world") {
                return Err(err(
                    "log",
                    "a job needs a log (a recorded run) or a world (a simulation)".into(),
                ));
            }
            let argv = to_argv(obj, &sim_keys, &JOB_KEYS[..], dir).map_err(|(k, m)| err(&k, m))?;
            let mut argv = argv;
            if let Some(w) = path_of("world")? {
                argv.push(format!("--world={}", w.display()));
            }
            let parsed =
                RunParser::try_parse_from(&argv).map_err(|e| err("job", clap_message(&e)))?;
            parsed.run.check().map_err(|e| err("job", e.to_string()))?;
            JobSource::Simulate(Box::new(parsed.run))
        }
    };
    let vkeys = variant_keys();
    let variant_objs: Vec<Map<String, Value>> = match obj.get("variants") {
        None => vec![Map::new()],
        Some(Value::Array(items)) if !items.is_empty() => items
            .iter()
            .enumerate()
            .map(|(i, v)| match v {
                Value::Object(m) => Ok(m.clone()),
                o => Err(err(
                    &format!("variants[{i}]"),
                    format!("expected an object, got {o}"),
                )),
            })
            .collect::<Result<_>>()?,
        Some(v) => {
            return Err(err(
                "variants",
                format!("expected a non-empty array of objects, got {v}"),
            ))
        }
    };
    let mut variants = Vec::new();
    let mut labels = BTreeSet::new();
    for (i, vo) in variant_objs.iter().enumerate() {
        let field = |k: &str| format!("variants[{i}].{k}");
        let label = match vo.get("label") {
            None => i.to_string(),
            Some(Value::String(s)) if s == crate::batch::runner::JOB_RECORD => {
                return Err(err(
                    &field("label"),
                    format!("{s:?} is the job's record file: choose another label"),
                ))
            }
            Some(Value::String(s)) if is_folder_name(s) => s.clone(),
            Some(v) => {
                return Err(err(
                    &field("label"),
                    format!("{v} is not a folder name (1-100 of A-Z a-z 0-9 . _ -)"),
                ))
            }
        };
        if !labels.insert(label.clone()) {
            return Err(err(
                &field("label"),
                format!("two variants of job {id:?} would both write {label:?}"),
            ));
        }
        let argv = to_argv(vo, &vkeys, &["label"], dir).map_err(|(k, m)| err(&field(&k), m))?;
        let parsed = VariantParser::try_parse_from(&argv)
            .map_err(|e| err(&format!("variants[{i}]"), clap_message(&e)))?;
        // Every value check that needs no world (the size default does).
        parsed
            .map
            .options(None)
            .map_err(|e| err(&format!("variants[{i}]"), e.to_string()))?;
        variants.push(VariantSpec {
            label,
            args: parsed.map,
        });
    }
    Ok(JobSpec {
        index,
        id,
        line,
        source,
        variants,
        spec: Value::Object(obj.clone()),
    })
}

impl Manifest {
    /// Reads and checks a manifest: TOML when the file name ends in `.toml`, else
    /// JSON Lines. Ids must be unique.
    pub fn load(path: &Path) -> Result<Manifest> {
        let text =
            crate::limits::read_input_text(path, crate::limits::MAX_LIST_FILE_BYTES, "a manifest")?;
        Manifest::parse(&text, path)
    }

    /// Parses manifest text (`path` names it in messages and anchors relative paths).
    pub fn parse(text: &str, path: &Path) -> Result<Manifest> {
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let is_toml = path.extension().is_some_and(|e| e == "toml");
        let objects: Vec<(usize, Map<String, Value>)> = if is_toml {
            toml_jobs(text, path)?
        } else {
            json_lines_jobs(text, path)?
        };
        let mut jobs = Vec::with_capacity(objects.len());
        let mut ids = std::collections::BTreeMap::new();
        for (index, (line, obj)) in objects.into_iter().enumerate() {
            let job = parse_job(&obj, index, line, path, &dir)?;
            // Ids name folders: unique ignoring case, as on a case-insensitive disk.
            if let Some((first, other)) =
                ids.insert(job.id.to_ascii_lowercase(), (line, job.id.clone()))
            {
                let how = if other == job.id {
                    String::new()
                } else {
                    format!(" ({other:?}: ids must differ in more than case, they name folders)")
                };
                return Err(Error::parse(
                    path,
                    line,
                    "id",
                    format!(
                        "{:?} is already the id of the job on line {first}{how}",
                        job.id
                    ),
                ));
            }
            jobs.push(job);
        }
        if jobs.is_empty() {
            return Err(Error::invalid(path, "the manifest lists no job"));
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            jobs,
        })
    }
}

fn json_lines_jobs(text: &str, path: &Path) -> Result<Vec<(usize, Map<String, Value>)>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let t = raw.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        match crate::strict_json::from_str(t) {
            Ok(Value::Object(m)) => out.push((line, m)),
            Ok(v) => {
                return Err(Error::parse(
                    path,
                    line,
                    "job",
                    format!("expected a JSON object, got {v}"),
                ))
            }
            Err(e) => return Err(Error::parse(path, line, "job", format!("not JSON: {e}"))),
        }
    }
    Ok(out)
}

fn toml_jobs(text: &str, path: &Path) -> Result<Vec<(usize, Map<String, Value>)>> {
    let table: toml::Table = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(1, |s| crate::error::line_of(text, s.start));
        Error::parse(path, line, "toml", e.message().to_string())
    })?;
    if let Some(k) = table.keys().find(|k| k.as_str() != "job") {
        let line = text
            .lines()
            .position(|l| l.trim_start().starts_with(k.as_str()))
            .map_or(1, |i| i + 1);
        return Err(Error::parse(
            path,
            line,
            k,
            "unknown top-level key (jobs are [[job]] tables)",
        ));
    }
    let header_lines: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.trim() == "[[job]]")
        .map(|(i, _)| i + 1)
        .collect();
    let jobs = match table.get("job") {
        None => return Ok(Vec::new()),
        Some(toml::Value::Array(a)) => a.clone(),
        Some(_) => return Err(Error::parse(path, 1, "job", "expected [[job]] tables")),
    };
    jobs.into_iter()
        .enumerate()
        .map(|(i, j)| {
            let line = header_lines.get(i).copied().unwrap_or(1);
            match serde_json::to_value(j) {
                Ok(Value::Object(m)) => Ok((line, m)),
                _ => Err(Error::parse(path, line, "job", "expected a table")),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest> {
        Manifest::parse(text, Path::new("dir/m.jsonl"))
    }

    #[test]
    fn keys_mirror_the_map_command() {
        let v = variant_keys();
        for k in [
            "fusion",
            "prior",
            "cell_mm",
            "size",
            "origin_mm",
            "poses",
            "model",
            "clamp_belief",
            "saturation",
            "repeats",
            "ism",
            "label",
        ] {
            assert!(v.contains(&k.to_string()), "{k} missing from {v:?}");
        }
        assert!(!v.contains(&"backend".to_string()));
        let s = simulation_keys();
        for k in [
            "world",
            "seed",
            "stops",
            "steps_per_stop",
            "nominal_odometry",
        ] {
            assert!(s.contains(&k.to_string()), "{k} missing from {s:?}");
        }
    }

    #[test]
    fn parses_both_kinds_of_job_and_resolves_paths() {
        let m = parse(
            "# comment\n\
             {\"id\": \"a\", \"log\": \"runs/a.jsonl\", \"variants\": [{\"fusion\": \"bayes\"}, {\"fusion\": \"pim-tan\", \"cell_mm\": 0.5, \"label\": \"fine\"}]}\n\
             \n\
             {\"id\": \"b\", \"world\": \"builtin:four_boxes\", \"seed\": 3, \"stops\": 100, \"variants\": [{\"origin_mm\": [-10, 5], \"size\": [300, 200], \"clamp_belief\": [0.12, 0.97]}]}\n",
        )
        .unwrap();
        assert_eq!(m.jobs.len(), 2);
        let a = &m.jobs[0];
        assert_eq!((a.index, a.line, a.id.as_str()), (0, 2, "a"));
        match &a.source {
            JobSource::Log { log, world } => {
                assert_eq!(log, Path::new("dir/runs/a.jsonl"));
                assert!(world.is_none());
            }
            o => panic!("{o:?}"),
        }
        assert_eq!(a.variants[0].label, "0");
        assert_eq!(a.variants[1].label, "fine");
        assert_eq!(a.variants[1].args.cell_mm, 0.5);
        assert_eq!(a.variants[1].args.fusion, "pim-tan");
        let b = &m.jobs[1];
        match &b.source {
            JobSource::Simulate(r) => {
                assert_eq!((r.seed, r.stops), (3, 100));
                assert_eq!(r.world.as_deref(), Some(Path::new("builtin:four_boxes")));
            }
            o => panic!("{o:?}"),
        }
        let o = b.variants[0].args.options(None).unwrap();
        assert_eq!(o.origin_mm, [-10.0, 5.0]);
        assert_eq!((o.cols, o.rows), (300, 200));
        assert_eq!(o.clamp_belief, Some((0.12, 0.97)));
    }

    #[test]
    fn errors_name_line_and_key() {
        let cases = [
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{\"cell\": 1}]}",
                "variants[0].cell",
                "unknown key",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{\"cell_mm\": \"big\"}]}",
                "variants[0]",
                "big",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{\"cell_mm\": -1}]}",
                "variants[0]",
                "--cell-mm",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{\"fusion\": \"nope\"}]}",
                "variants[0]",
                "nope",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"seed\": 3}",
                "seed",
                "recorded log",
            ),
            ("{\"id\": \"../x\", \"log\": \"x\"}", "id", "folder name"),
            (
                "{\"id\": \"summary.csv\", \"log\": \"x\"}",
                "id",
                "summaries",
            ),
            ("{\"log\": \"x\"}", "id", "missing"),
            ("{\"id\": \"a\"}", "log", "needs a log"),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"colour\": 1}",
                "colour",
                "unknown job key",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{}, {\"label\": \"0\"}]}",
                "variants[1].label",
                "both write",
            ),
            (
                "{\"id\": \"a\", \"log\": \"x\", \"variants\": [{\"label\": \"job.json\"}]}",
                "variants[0].label",
                "record file",
            ),
            (
                "{\"id\": \"a\", \"world\": \"w\", \"stops\": \"many\"}",
                "job",
                "many",
            ),
            ("{\"id\": \"a\", \"log\": \"x\"", "job", "not JSON"),
        ];
        for (line, field, msg) in cases {
            let text = format!("\n{line}\n");
            let e = parse(&text).expect_err(line).to_string();
            assert!(
                e.starts_with(&format!("dir/m.jsonl:2: {field}: ")) && e.contains(msg),
                "{line}: {e}"
            );
        }
        let e = parse("{\"id\": \"a\", \"log\": \"x\"}\n{\"id\": \"a\", \"log\": \"y\"}\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2: id:") && e.contains("line 1"), "{e}");
    }

    #[test]
    fn toml_manifests_parse_like_json_lines() {
        let text = "[[job]]\nid = \"a\"\nlog = \"a.jsonl\"\n\n[[job.variants]]\nfusion = \"all\"\n\n[[job]]\nid = \"b\"\nworld = \"builtin:passage\"\nstops = 20\n";
        let m = Manifest::parse(text, Path::new("m.toml")).unwrap();
        assert_eq!(m.jobs.len(), 2);
        assert_eq!(m.jobs[0].variants[0].args.fusion, "all");
        assert_eq!((m.jobs[0].line, m.jobs[1].line), (1, 8));
        let e = Manifest::parse(
            "[[job]]\nid = \"a\"\nlog = \"x\"\nbogus = 1\n",
            Path::new("m.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("m.toml:1: bogus:"), "{e}");
    }
}
