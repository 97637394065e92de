//! The HTTP routes (docs/service.md): `/v1/runs`, `/v1/maps`, `/healthz`, `/metrics`
//! and the page at `/`.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, RawQuery, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Map, Value};

use crate::limits::{human, MemoryBudget};
use crate::service::jobs::{JobState, MapRecord, Submitted};
use crate::service::metrics::Gauges;
use crate::service::options::{as_keys, MapRequest};
use crate::service::run_cache::CachedRun;
use crate::service::store::{content_id, is_id, now_s};
use crate::service::worker::{parse_run, plan};
use crate::service::Service;

type Shared = State<Arc<Service>>;

/// An error response: the status and a JSON body `{"error": "..."}`.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({ "error": self.1 }))).into_response()
    }
}

fn bad(msg: impl Into<String>) -> ApiError {
    ApiError(StatusCode::BAD_REQUEST, msg.into())
}

fn not_found(what: &str, id: &str) -> ApiError {
    ApiError(StatusCode::NOT_FOUND, format!("no {what} {id:?}"))
}

fn internal(e: impl std::fmt::Display) -> ApiError {
    ApiError(
        StatusCode::INTERNAL_SERVER_ERROR,
        format!("internal error: {e}"),
    )
}

/// The service's router.
pub fn router(s: Arc<Service>) -> Router {
    let limit = usize::try_from(s.config.max_upload).unwrap_or(usize::MAX);
    Router::new()
        .route("/", get(page))
        .route("/healthz", get(healthz))
        .route("/metrics", get(prometheus))
        .route("/v1/runs", post(upload).get(list_runs))
        .route("/v1/runs/{id}", get(get_run))
        .route("/v1/runs/{id}/run.jsonl", get(run_file))
        .route("/v1/runs/{id}/maps", post(request_map))
        .route("/v1/maps", get(list_maps))
        .route("/v1/maps/{id}", get(map_status))
        .route("/v1/maps/{id}/{file}", get(map_file))
        .route("/v1/maps/{id}/{variant}/{file}", get(variant_file))
        .fallback(|| async {
            ApiError(
                StatusCode::NOT_FOUND,
                "no such route (see /v1 in docs/service.md)".into(),
            )
        })
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(s.clone(), guard))
        .layer(middleware::from_fn_with_state(s.clone(), access_log))
        .with_state(s)
}

/// Every request's latency into `/metrics`; with `--verbose`, one line per request on
/// standard error: method, path, status and milliseconds (refused requests included).
async fn access_log(State(s): Shared, req: Request, next: Next) -> Response {
    let (method, path) = (req.method().clone(), req.uri().path().to_string());
    let t0 = std::time::Instant::now();
    let r = next.run(req).await;
    let secs = t0.elapsed().as_secs_f64();
    s.metrics.observe_request(secs);
    if s.config.verbose {
        eprintln!(
            "gridfuse serve: {method} {path} {} {:.1} ms",
            r.status().as_u16(),
            secs * 1e3
        );
    }
    r
}

fn is_form(h: &HeaderMap) -> bool {
    h.get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/x-www-form-urlencoded"))
}

/// Whether `given` is the token (compared in time independent of where they differ).
fn token_matches(s: &Service, given: &str) -> bool {
    let Some(t) = &s.config.token else {
        return true;
    };
    let (a, b) = (t.as_bytes(), given.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn bearer_ok(s: &Service, h: &HeaderMap) -> bool {
    let given = h
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .unwrap_or("");
    token_matches(s, given.trim())
}

/// The host part of an authority (`host`, `host:port`, `[v6]:port`), lower-case.
fn host_of(authority: &str) -> String {
    let a = authority.trim();
    let host = if let Some(rest) = a.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        a.rsplit_once(':').map_or(a, |(h, port)| {
            if port.chars().all(|c| c.is_ascii_digit()) {
                h
            } else {
                a
            }
        })
    };
    host.trim_end_matches('.').to_ascii_lowercase()
}

/// Whether the `Host` header names this server: an IP address (no name to rebind),
/// `localhost` (or a name under `.localhost`), or one of `allowed` (`--allow-host`).
/// A request without `Host` (HTTP/1.0 clients) passes: browsers always send one.
pub fn host_allowed(headers: &HeaderMap, allowed: &[String]) -> std::result::Result<(), String> {
    let Some(v) = headers.get(header::HOST) else {
        return Ok(());
    };
    let Ok(text) = v.to_str() else {
        return Err("a Host header that is not text".into());
    };
    let host = host_of(text);
    let ok = host.parse::<std::net::IpAddr>().is_ok()
        || host == "localhost"
        || host.ends_with(".localhost")
        || allowed.iter().any(|a| host_of(a) == host);
    if ok {
        Ok(())
    } else {
        Err(format!(
            "Host {text:?} is not a name this server answers to"
        ))
    }
}

/// A state-changing request from a browser must come from this server's own page:
/// its `Origin` (or, without one, its `Referer`) must name the authority in `Host`,
/// and `Sec-Fetch-Site`, when sent, must say `same-origin` or `none` (every value of
/// it). Clients that send none of these (curl, scripts) pass; the token still applies.
pub fn same_origin(headers: &HeaderMap) -> std::result::Result<(), String> {
    let text = |name: &str| headers.get(name).map(|v| v.to_str().unwrap_or("\u{fffd}"));
    if let Some(site) = text("sec-fetch-site") {
        let all_same = site.split(',').all(|v| {
            let v = v.trim();
            v.eq_ignore_ascii_case("same-origin") || v.eq_ignore_ascii_case("none")
        });
        if !all_same {
            return Err(format!(
                "a request from another site (Sec-Fetch-Site: {site})"
            ));
        }
    }
    let (what, source) = match (text("origin"), text("referer")) {
        (Some(o), _) => ("Origin", o),
        (None, Some(r)) => ("Referer", r),
        (None, None) => return Ok(()),
    };
    // scheme://authority[/path]
    let authority = source
        .split_once("://")
        .map(|(_, rest)| rest.split(['/', '?', '#']).next().unwrap_or(""));
    let host = text("host").unwrap_or("");
    match authority {
        Some(a) if !a.is_empty() && !host.is_empty() && a.eq_ignore_ascii_case(host.trim()) => {
            Ok(())
        }
        _ => Err(format!(
            "a request from another origin ({what}: {source}, this server: {host})"
        )),
    }
}

fn unauthorised() -> Response {
    let mut r = ApiError(
        StatusCode::UNAUTHORIZED,
        "writes need the server's token: Authorization: Bearer TOKEN".into(),
    )
    .into_response();
    r.headers_mut()
        .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    r
}

/// Bytes of a refused write's body read before answering, so that a client that sends
/// a small body reads the answer instead of a broken connection; a larger one is not
/// read (the connection is closed).
const DRAIN_BYTES: usize = 64 << 10;

/// Every request: counted; writes checked for the declared body size, a cross-site
/// origin and the token before the body is read; uploads bounded in number; a time
/// limit.
async fn guard(State(s): Shared, req: Request, next: Next) -> Response {
    s.metrics.add_request();
    // DNS rebinding: a name the attacker controls, pointed at this machine, reaches
    // the server with that name in Host. Only names this server answers to pass.
    if let Err(why) = host_allowed(req.headers(), &s.config.allow_hosts) {
        return refuse(
            req,
            ApiError(
                StatusCode::MISDIRECTED_REQUEST,
                format!(
                    "{why} (this server answers to IP addresses, localhost and --allow-host names)"
                ),
            )
            .into_response(),
        )
        .await;
    }
    let mut _upload_permit = None;
    if req.method() == Method::POST {
        let declared = req
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u64>().ok());
        if declared.is_some_and(|n| n > s.config.max_upload) {
            // The body is not read: the connection cannot carry another request.
            return closing(too_large(&s).into_response());
        }
        // A page of another site posting through the operator's browser.
        if let Err(why) = same_origin(req.headers()) {
            return refuse(
                req,
                ApiError(
                    StatusCode::FORBIDDEN,
                    format!("{why}: writes come from this server's page or from clients that send no Origin"),
                )
                .into_response(),
            )
            .await;
        }
        // Only the page's map form carries the token in a field (checked by its
        // handler); every other write needs the header.
        let form_route = req.uri().path().starts_with("/v1/runs/")
            && req.uri().path().ends_with("/maps")
            && is_form(req.headers());
        if s.config.token.is_some() && !form_route && !bearer_ok(&s, req.headers()) {
            return refuse(req, unauthorised()).await;
        }
        if req.uri().path() == "/v1/runs" {
            _upload_permit = s.uploads.acquire().await.ok();
        }
    }
    match tokio::time::timeout(s.config.request_timeout, next.run(req)).await {
        Ok(mut r) => {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                r.headers_mut()
                    .insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            r
        }
        Err(_) => ApiError(
            StatusCode::REQUEST_TIMEOUT,
            format!(
                "the request took longer than this server's limit of {} s (--request-timeout)",
                s.config.request_timeout.as_secs_f64()
            ),
        )
        .into_response(),
    }
}

/// `r` with `Connection: close`.
fn closing(mut r: Response) -> Response {
    r.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

/// Answers a refused write with `r`, after reading at most [`DRAIN_BYTES`] of its body
/// (and closing the connection when there is more).
async fn refuse(req: Request, r: Response) -> Response {
    match axum::body::to_bytes(req.into_body(), DRAIN_BYTES).await {
        Ok(_) => r,
        Err(_) => closing(r),
    }
}

fn too_large(s: &Service) -> ApiError {
    s.metrics.add_rejected(false);
    ApiError(
        StatusCode::PAYLOAD_TOO_LARGE,
        format!(
            "the body is larger than this server's limit of {} (--max-upload)",
            human(s.config.max_upload)
        ),
    )
}

fn body(s: &Service, b: Result<Bytes, BytesRejection>) -> Result<Bytes, ApiError> {
    b.map_err(|r| {
        if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            too_large(s)
        } else {
            bad(format!("cannot read the body: {}", r.body_text()))
        }
    })
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f).await.map_err(internal)?
}

async fn healthz() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}

/// The gauges of `/metrics`.
pub fn gauges(s: &Service) -> Gauges {
    Gauges {
        jobs: s.jobs.lock().counts(),
        runs: s.store.runs().map_or(0, |r| r.len()),
        backend: s.backend.clone(),
        adapter: s.adapter.clone(),
        queue_capacity: s.jobs.capacity,
    }
}

async fn prometheus(State(s): Shared) -> Result<Response, ApiError> {
    // The gauges count the stored runs: disk work, off the async threads.
    let text = blocking(move || Ok(s.metrics.render(&gauges(&s)))).await?;
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
        .into_response())
}

async fn page(State(s): Shared) -> Result<Html<String>, ApiError> {
    blocking(move || crate::service::page::render(&s).map(Html).map_err(internal)).await
}

/// `POST /v1/runs`: stores a run log; `201 {"id", "stops"}` (`200` when the same log
/// was uploaded before).
async fn upload(
    State(s): Shared,
    RawQuery(query): RawQuery,
    b: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let name = run_name(query.as_deref())?;
    let b = body(&s, b)?;
    blocking(move || {
        let log = parse_run(&b, MemoryBudget::default()).map_err(|e| bad(e.to_string()))?;
        let id = content_id(&[b"run", &b]);
        let stops = log.stops.len();
        let existed = s.store.has_run(&id);
        if !existed {
            let summary = json!({
                "stops": stops,
                "bytes": b.len(),
                "world": log.header.world,
                "uploaded": now_s(),
                "name": name,
            });
            s.store.put_run(&id, &b, &summary).map_err(internal)?;
            eprintln!("gridfuse serve: run {id} uploaded ({stops} stops)");
        } else if let Some(n) = &name {
            s.store.name_run(&id, n).map_err(internal)?;
        }
        s.runs.put(&id, Arc::new(CachedRun { bytes: b, log }));
        let status = if existed {
            StatusCode::OK
        } else {
            StatusCode::CREATED
        };
        Ok((
            status,
            [(header::LOCATION, format!("/v1/runs/{id}"))],
            Json(json!({ "id": id, "stops": stops })),
        )
            .into_response())
    })
    .await
}

async fn list_runs(State(s): Shared) -> Result<Json<Value>, ApiError> {
    let runs = blocking(move || s.store.runs().map_err(internal)).await?;
    Ok(Json(
        json!({ "runs": runs.into_iter().map(run_json).collect::<Vec<_>>() }),
    ))
}

/// The `name` of an upload (`POST /v1/runs?name=NAME`): 1-100 characters, no control
/// characters; the only query key.
fn run_name(query: Option<&str>) -> Result<Option<String>, ApiError> {
    let Some(q) = query else {
        return Ok(None);
    };
    let mut name = None;
    for (k, v) in serde_urlencoded_pairs(q.as_bytes()).map_err(|e| bad(format!("query: {e}")))? {
        if k != "name" {
            return Err(bad(format!("query: unknown key {k:?} (known: name)")));
        }
        let v = v.trim().to_string();
        if v.is_empty() || v.chars().count() > 100 || v.chars().any(char::is_control) {
            return Err(bad(
                "query: name: 1 to 100 characters, no control characters",
            ));
        }
        name = Some(v);
    }
    Ok(name)
}

/// A stored run summary as the API shows it: `uploaded` as an RFC 3339 time.
fn run_json(mut v: Value) -> Value {
    if let Some(t) = v["uploaded"].as_f64() {
        v["uploaded"] = crate::service::jobs::rfc3339(t).into();
    }
    v
}

fn check_id(what: &str, id: &str) -> Result<(), ApiError> {
    if is_id(id) {
        Ok(())
    } else {
        Err(bad(format!(
            "{what} id {id:?}: expected 32 hexadecimal digits (as POST returned)"
        )))
    }
}

async fn get_run(State(s): Shared, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    check_id("run", &id)?;
    let runs = blocking(move || s.store.runs().map_err(internal)).await?;
    runs.into_iter()
        .find(|r| r["id"] == id.as_str())
        .map(|r| Json(run_json(r)))
        .ok_or_else(|| not_found("run", &id))
}

async fn run_file(State(s): Shared, Path(id): Path<String>) -> Result<Response, ApiError> {
    check_id("run", &id)?;
    if !s.store.has_run(&id) {
        return Err(not_found("run", &id));
    }
    let store = s.store.clone();
    let bytes = blocking(move || store.run_bytes(&id).map_err(internal)).await?;
    Ok(([(header::CONTENT_TYPE, "application/x-ndjson")], bytes).into_response())
}

/// A form's fields as request options (empty ones left out), and its token.
fn form_options(b: &[u8]) -> Result<(Vec<u8>, String), ApiError> {
    let fields: Vec<(String, String)> =
        serde_urlencoded_pairs(b).map_err(|e| bad(format!("options: a bad form: {e}")))?;
    let mut obj = Map::new();
    let mut token = String::new();
    for (k, v) in fields {
        if k == "token" {
            token = v;
        } else if !crate::service::options::option_keys().contains(&k.as_str()) {
            return Err(bad(format!(
                "options: unknown key {k:?} (known: {}; a JSON body must start with '{{')",
                crate::service::options::option_keys().join(", ")
            )));
        } else if !v.trim().is_empty() {
            obj.insert(k, Value::String(v.trim().to_string()));
        }
    }
    Ok((
        serde_json::to_vec(&Value::Object(obj)).expect("JSON"),
        token,
    ))
}

/// `application/x-www-form-urlencoded` pairs.
fn serde_urlencoded_pairs(b: &[u8]) -> Result<Vec<(String, String)>, String> {
    let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
    let decode = |s: &str| -> Result<String, String> {
        let s = s.replace('+', " ");
        let bytes = s.as_bytes();
        let mut out = Vec::with_capacity(bytes.len());
        let mut i = 0;
        while i < bytes.len() {
            if bytes[i] == b'%' {
                let hex = s.get(i + 1..i + 3).ok_or("a truncated %-escape")?;
                out.push(u8::from_str_radix(hex, 16).map_err(|_| "a bad %-escape")?);
                i += 3;
            } else {
                out.push(bytes[i]);
                i += 1;
            }
        }
        String::from_utf8(out).map_err(|e| e.to_string())
    };
    text.split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            Ok((decode(k)?, decode(v)?))
        })
        .collect()
}

fn retry_after(s: &Service) -> u64 {
    let per_map = if s.metrics.maps() > 0 {
        s.metrics.busy_s() / s.metrics.maps() as f64
    } else {
        0.1
    };
    let queued = s.jobs.lock().queue.len() as f64;
    (queued * per_map).ceil().clamp(1.0, 60.0) as u64
}

fn map_response(id: &str, state: &JobState, form: bool) -> Response {
    if form {
        return (
            StatusCode::SEE_OTHER,
            [(header::LOCATION, format!("/#map-{id}"))],
        )
            .into_response();
    }
    let status = match state {
        JobState::Queued | JobState::Running => StatusCode::ACCEPTED,
        _ => StatusCode::OK,
    };
    (
        status,
        [(header::LOCATION, format!("/v1/maps/{id}"))],
        Json(json!({ "id": id, "state": state.name() })),
    )
        .into_response()
}

/// `POST /v1/runs/{id}/maps`: queues a map of the run; `202 {"id", "state"}` (`200`
/// when the same map is done already).
async fn request_map(
    State(s): Shared,
    Path(run): Path<String>,
    headers: HeaderMap,
    b: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let b = body(&s, b)?;
    // `curl -d '{...}'` sends JSON as a form: a body that starts with `{` is JSON.
    let form = is_form(&headers) && !b.trim_ascii_start().starts_with(b"{");
    if !form && !bearer_ok(&s, &headers) {
        return Ok(unauthorised());
    }
    let b = if form {
        let (json_body, token) = form_options(&b)?;
        if !token_matches(&s, &token) {
            return Ok(unauthorised());
        }
        json_body
    } else {
        b.to_vec()
    };
    let req = MapRequest::parse(&b).map_err(bad)?;
    check_id("run", &run)?;
    if !s.store.has_run(&run) {
        return Err(not_found("run", &run));
    }
    let norm = serde_json::to_string(&req.normalised).expect("JSON");
    let id = content_id(&[b"map", run.as_bytes(), norm.as_bytes()]);
    if let Some(r) = s.jobs.get(&id) {
        if !matches!(r.state, JobState::Failed(_)) {
            return Ok(map_response(&id, &r.state, form));
        }
    }
    if s.jobs.lock().queue.len() >= s.jobs.capacity {
        return Ok(full(&s));
    }
    let s2 = s.clone();
    let run2 = run.clone();
    let spec = req.spec.clone();
    blocking(move || {
        let run = s2.run(&run2).map_err(internal)?;
        let robot = run
            .log
            .header
            .robot_name()
            .map_err(|e| bad(format!("the run's robot: {e}")))?;
        let model = spec
            .load_model_for(&robot)
            .map_err(|e| bad(format!("options: {e}")))?;
        plan(&run.log, &spec, &model, &s2.config, false)
            .map(|_| ())
            .map_err(|e| bad(as_keys(&e.to_string())))
    })
    .await?;
    let created = now_s();
    let rec = MapRecord {
        id: id.clone(),
        run: run.clone(),
        options: req.normalised.clone(),
        created,
        state: JobState::Queued,
    };
    let request = json!({ "run": run, "options": req.normalised, "created": created });
    // The request file is written (and flushed) before the job is queued: disk work,
    // off the async threads.
    let s2 = s.clone();
    let id2 = id.clone();
    let submitted = blocking(move || {
        let store = s2.store.clone();
        s2.jobs
            .submit(rec, |retry| {
                if retry {
                    store.clear_error(&id2);
                }
                store.put_request(&id2, &request)
            })
            .map_err(internal)
    })
    .await?;
    if submitted == Submitted::Queued {
        eprintln!("gridfuse serve: map {id} of run {run} queued");
    }
    match submitted {
        Submitted::Queued => Ok(map_response(&id, &JobState::Queued, form)),
        Submitted::Existing(st) => Ok(map_response(&id, &st, form)),
        Submitted::Full => Ok(full(&s)),
    }
}

fn full(s: &Service) -> Response {
    s.metrics.add_rejected(true);
    let secs = retry_after(s);
    let mut r = ApiError(
        StatusCode::TOO_MANY_REQUESTS,
        format!(
            "the queue is full ({} jobs, --queue); try again in {} s",
            s.jobs.capacity, secs
        ),
    )
    .into_response();
    r.headers_mut()
        .insert(header::RETRY_AFTER, HeaderValue::from(secs));
    r
}

async fn list_maps(State(s): Shared) -> Json<Value> {
    let t = s.jobs.lock();
    let maps: Vec<Value> = t
        .order
        .iter()
        .filter_map(|id| t.maps.get(id))
        .map(MapRecord::status_json)
        .collect();
    Json(json!({ "maps": maps }))
}

async fn map_status(State(s): Shared, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    check_id("map", &id)?;
    s.jobs
        .get(&id)
        .map(|r| Json(r.status_json()))
        .ok_or_else(|| not_found("map", &id))
}

/// The files a map folder holds that clients may fetch, with their media types.
const FILES: [(&str, &str); 7] = [
    ("map.png", "image/png"),
    ("map.pgm", "image/x-portable-graymap"),
    ("map.yaml", "application/yaml"),
    ("map.npy", "application/octet-stream"),
    ("metrics.json", "application/json"),
    ("maps.png", "image/png"),
    ("run.jsonl", "application/x-ndjson"),
];

async fn send_file(
    s: &Service,
    id: &str,
    variant: Option<&str>,
    file: &str,
) -> Result<Response, ApiError> {
    check_id("map", id)?;
    let Some((_, mime)) = FILES.iter().find(|(n, _)| *n == file) else {
        return Err(ApiError(
            StatusCode::NOT_FOUND,
            format!(
                "no file {file:?} (a map has {})",
                FILES.map(|(n, _)| n).join(", ")
            ),
        ));
    };
    let rec = s.jobs.get(id).ok_or_else(|| not_found("map", id))?;
    if !matches!(rec.state, JobState::Done(_)) {
        return Err(ApiError(
            StatusCode::CONFLICT,
            format!(
                "map {id} is {}: its files are there once its state is done",
                rec.state.name()
            ),
        ));
    }
    let mut path = s.store.out_dir(id);
    if let Some(v) = variant {
        if !crate::service::page::is_label(v) {
            return Err(bad(format!("bad variant name {v:?}")));
        }
        path = path.join(v);
    }
    let path = path.join(file);
    // Streamed from the file (a map.npy can be tens of MB): never held whole.
    match crate::service::store::open_regular(&path).map(tokio::fs::File::from_std) {
        Ok(f) => {
            let len = f.metadata().await.map(|m| m.len()).ok();
            let body = axum::body::Body::from_stream(tokio_util::io::ReaderStream::new(f));
            let mut r = ([(header::CONTENT_TYPE, *mime)], body).into_response();
            if let Some(n) = len {
                r.headers_mut()
                    .insert(header::CONTENT_LENGTH, HeaderValue::from(n));
            }
            Ok(r)
        }
        Err(_) => Err(ApiError(
            StatusCode::NOT_FOUND,
            match variant {
                Some(v) => format!("map {id} has no {v}/{file}"),
                None => format!(
                    "map {id} has no {file}{}",
                    if rec.options["fusion"] == "all" {
                        " at its top: it has several rules, one folder each (GET /v1/maps/ID/RULE/FILE)"
                    } else {
                        ""
                    }
                ),
            },
        )),
    }
}

async fn map_file(
    State(s): Shared,
    Path((id, file)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    send_file(&s, &id, None, &file).await
}

async fn variant_file(
    State(s): Shared,
    Path((id, variant, file)): Path<(String, String, String)>,
) -> Result<Response, ApiError> {
    send_file(&s, &id, Some(&variant), &file).await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_static(v));
        }
        h
    }

    #[test]
    fn hosts_are_ip_addresses_localhost_or_allowed_names() {
        let allowed = vec!["Mapper.Lab".to_string()];
        for (host, ok) in [
            ("127.0.0.1:8080", true),
            ("10.1.2.3", true),
            ("[::1]:8080", true),
            ("localhost", true),
            ("LOCALHOST:9", true),
            ("app.localhost:1", true),
            ("mapper.lab:8080", true),
            ("mapper.lab.", true),
            ("evil.example", false),
            ("127.0.0.1.nip.io:8080", false),
            ("localhost.evil.example", false),
        ] {
            assert_eq!(
                host_allowed(&headers(&[("host", host)]), &allowed).is_ok(),
                ok,
                "{host}"
            );
        }
        assert!(host_allowed(&HeaderMap::new(), &[]).is_ok());
    }

    #[test]
    fn writes_from_another_origin_are_refused() {
        let h = |pairs| same_origin(&headers(pairs)).is_ok();
        assert!(h(&[("host", "127.0.0.1:8080")]));
        assert!(h(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:8080")
        ]));
        assert!(h(&[
            ("host", "localhost:8080"),
            ("referer", "http://localhost:8080/x?y")
        ]));
        assert!(h(&[("host", "h:1"), ("sec-fetch-site", "none")]));
        assert!(!h(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:9090")
        ]));
        assert!(!h(&[("host", "127.0.0.1:8080"), ("origin", "null")]));
        assert!(!h(&[("origin", "http://127.0.0.1:8080")]));
        assert!(!h(&[
            ("host", "h:1"),
            ("sec-fetch-site", "same-origin, cross-site")
        ]));
        assert!(!h(&[("host", "h:1"), ("sec-fetch-site", "same-site")]));
    }
}
