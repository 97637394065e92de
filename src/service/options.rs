//! A map request's options: the JSON body of `POST /v1/runs/{id}/maps`.
//!
//! The keys are the `map` command's long options with `_` for `-`, as in the batch
//! manifest (`fusion`, `prior`, `cell_mm`, `size`, `origin_mm`, `poses`, `model`,
//! `clamp_belief`, `saturation`, …). Values are checked by the command line's own
//! parser, so a request fails with the message the CLI gives, naming the key.

use clap::Parser;
use serde_json::{json, Map, Value};

use crate::cli::map_args::MapArgs;
use crate::ism::model_file::BUILTIN_MODELS;

/// The keys a request may have.
pub const OPTION_KEYS: [&str; 18] = [
    "fusion",
    "pim_k",
    "prior",
    "eps",
    "clamp_belief",
    "saturation",
    "repeats",
    "repeat_mm",
    "repeat_deg",
    "repeat_counts",
    "poses",
    "ism",
    "model",
    "cell_mm",
    "size",
    "origin_mm",
    "extent_mm",
    "max_memory",
];

/// `map`'s options, parsed from a request's keys.
#[derive(Debug, Parser)]
#[command(name = "options", no_binary_name = true)]
struct OptionParser {
    #[command(flatten)]
    map: MapArgs,
}

/// A checked map request.
#[derive(Debug, Clone)]
pub struct MapRequest {
    /// The options as the `map` command would hold them.
    pub args: MapArgs,
    /// Every option with its value (defaults filled in, numbers as parsed): two
    /// requests that mean the same have the same normalised form.
    pub normalised: Value,
}

/// A value as one command-line argument: strings as they are, numbers in Rust's
/// shortest form, arrays of numbers joined (`x` for `size`, `,` otherwise).
fn arg_value(key: &str, v: &Value) -> std::result::Result<String, String> {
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
            Ok(parts.join(if key == "size" { "x" } else { "," }))
        }
        _ => Err(format!("expected a string, a number or an array, got {v}")),
    }
}

/// The `--long-option` names in a message, written as the request's keys.
pub fn as_keys(msg: &str) -> String {
    let mut out = msg.to_string();
    // Longest first, so that `--repeat-mm` is not taken for `--repeats`' prefix.
    let mut keys: Vec<&str> = OPTION_KEYS.to_vec();
    keys.push("backend");
    keys.sort_by_key(|k| std::cmp::Reverse(k.len()));
    for k in keys {
        let flag = format!("--{}", k.replace('_', "-"));
        out = out.replace(&flag, &format!("`{}`", k.replace('-', "_")));
    }
    out
}

/// A model named in a request: only the built-in ones (`builtin:NAME` or `NAME`);
/// a server's files are not for its clients to name.
fn model_name(v: &Value) -> std::result::Result<String, String> {
    let names: Vec<&str> = BUILTIN_MODELS.iter().map(|(n, _, _)| *n).collect();
    let bad = || {
        format!(
            "model: expected a built-in model name ({}), got {v}",
            names
                .iter()
                .map(|n| format!("builtin:{n}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let s = v.as_str().ok_or_else(bad)?;
    let name = s.strip_prefix("builtin:").unwrap_or(s);
    if names.contains(&name) {
        Ok(format!("builtin:{name}"))
    } else {
        Err(bad())
    }
}

impl MapRequest {
    /// Parses a request body (a JSON object; an empty body means all defaults).
    /// Errors are messages for a `400` response.
    pub fn parse(body: &[u8]) -> std::result::Result<MapRequest, String> {
        let text = std::str::from_utf8(body)
            .map_err(|e| format!("options: the body is not UTF-8 text: {e}"))?;
        let obj: Map<String, Value> = if text.trim().is_empty() {
            Map::new()
        } else {
            match serde_json::from_str::<Value>(text) {
                Ok(Value::Object(o)) => o,
                Ok(other) => {
                    return Err(format!(
                        "options: expected a JSON object of options, got {}",
                        kind(&other)
                    ))
                }
                Err(e) => return Err(format!("options: not valid JSON: {e}")),
            }
        };
        let mut argv = Vec::new();
        for (k, v) in &obj {
            if !OPTION_KEYS.contains(&k.as_str()) {
                return Err(format!(
                    "options: unknown key {k:?} (known: {})",
                    OPTION_KEYS.join(", ")
                ));
            }
            if v.is_null() {
                continue;
            }
            let val = if k == "model" {
                model_name(v)?
            } else {
                arg_value(k, v).map_err(|m| format!("options: {k}: {m}"))?
            };
            // `--key=value` keeps values that start with '-' (origins) values.
            argv.push(format!("--{}={val}", k.replace('_', "-")));
        }
        let parsed = OptionParser::try_parse_from(&argv).map_err(|e| {
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("").trim();
            let first = first.strip_prefix("error: ").unwrap_or(first);
            format!("options: {}", as_keys(first))
        })?;
        let args = parsed.map;
        // A network file does not go with the analytic model: refused now, not when
        // the job runs.
        args.load_model()
            .map_err(|e| format!("options: {}", as_keys(&e.to_string())))?;
        // Check every value now (the grid of a map that follows the run is known only
        // with the run: that is checked when the job is queued).
        args.options(None)
            .map_err(|e| format!("options: {}", as_keys(&e.to_string())))?;
        let normalised = normalise(&args);
        Ok(MapRequest { args, normalised })
    }
}

impl MapRequest {
    /// The options back from their normalised form (a stored request).
    pub fn from_normalised(v: &Value) -> crate::Result<MapArgs> {
        let body = serde_json::to_vec(v).expect("JSON of plain values");
        MapRequest::parse(&body)
            .map(|r| r.args)
            .map_err(crate::Error::Usage)
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Every option of `a` as JSON, defaults included (`max_memory` only when it is not
/// the default: it bounds the job, it does not change the map).
pub fn normalise(a: &MapArgs) -> Value {
    let f = crate::pipeline::map_job::json_f32;
    let analytic = a.ism == crate::ism::IsmKind::Analytic;
    let mut v = json!({
        "fusion": a.fusion,
        "pim_k": f(a.pim_k),
        "prior": a.prior,
        "eps": f(a.eps),
        "clamp_belief": a.clamp_belief,
        "saturation": a.saturation,
        "repeats": a.repeats,
        "repeat_mm": f(a.repeat_mm),
        "repeat_deg": f(a.repeat_deg),
        "repeat_counts": f(a.repeat_counts),
        "poses": a.poses,
        "ism": a.ism.as_str(),
        // No model is the default one: the same map, the same id. The analytic model
        // takes none.
        "model": if analytic {
            Value::Null
        } else {
            a.model.as_ref().map_or_else(
                || format!("builtin:{}", BUILTIN_MODELS[0].0),
                |p| p.display().to_string(),
            ).into()
        },
        "cell_mm": f(a.cell_mm),
        "size": a.size,
        "origin_mm": a.origin_mm,
        "extent_mm": a.extent_mm,
    });
    if a.memory.max_memory != crate::limits::MemoryArg::default().max_memory {
        v["max_memory"] = a.memory.max_memory.into();
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_requests_round_trip_and_a_model_with_them_is_refused() {
        let r = MapRequest::parse(br#"{"ism": "analytic"}"#).unwrap();
        assert!(r.normalised["model"].is_null());
        let back = MapRequest::from_normalised(&r.normalised).unwrap();
        assert_eq!(back.ism, crate::ism::IsmKind::Analytic);
        assert!(back.load_model().is_ok());
        let e = MapRequest::parse(br#"{"ism": "analytic", "model": "builtin:paper"}"#).unwrap_err();
        assert!(e.contains("`model`") && e.contains("analytic"), "{e}");
    }

    #[test]
    fn max_memory_is_a_key_and_bounds_the_job() {
        let r = MapRequest::parse(br#"{"max_memory": "64MiB"}"#).unwrap();
        assert_eq!(r.args.memory.max_memory, 64 << 20);
        assert_eq!(r.normalised["max_memory"], 64u64 << 20);
        let back = MapRequest::from_normalised(&r.normalised).unwrap();
        assert_eq!(back.memory.max_memory, 64 << 20);
        // The default is left out of the normalised form (the same id as before).
        let d = MapRequest::parse(b"{}").unwrap();
        assert!(d.normalised.get("max_memory").is_none());
        let e = MapRequest::parse(br#"{"max_memory": "lots"}"#).unwrap_err();
        assert!(e.contains("max_memory"), "{e}");
    }
}
