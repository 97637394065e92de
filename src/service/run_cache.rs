//! Parsed runs kept in memory, so that a map request and its job do not read and
//! parse the same log again.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

use crate::runlog::RunLog;

/// A stored run: its bytes (copied into each map's folder) and the parsed log.
#[derive(Debug)]
pub struct CachedRun {
    /// The log as uploaded.
    pub bytes: axum::body::Bytes,
    /// The parsed log.
    pub log: RunLog,
}

#[derive(Debug, Default)]
struct Inner {
    runs: HashMap<String, Arc<CachedRun>>,
    order: VecDeque<String>,
    bytes: u64,
}

/// Runs in the order they were stored or loaded, the oldest leaving first, up to a
/// byte budget (the log's bytes
/// counted twice: once as text, once parsed).
#[derive(Debug)]
pub struct RunCache {
    inner: Mutex<Inner>,
    budget: u64,
}

impl RunCache {
    /// An empty cache of at most `budget` bytes.
    pub fn new(budget: u64) -> RunCache {
        RunCache {
            inner: Mutex::new(Inner::default()),
            budget,
        }
    }

    fn cost(r: &CachedRun) -> u64 {
        2 * r.bytes.len() as u64
    }

    /// The run `id`, if cached.
    pub fn get(&self, id: &str) -> Option<Arc<CachedRun>> {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .runs
            .get(id)
            .cloned()
    }

    /// Keeps `run` as `id`, dropping the oldest runs beyond the budget (a run larger
    /// than the whole budget is not kept).
    pub fn put(&self, id: &str, run: Arc<CachedRun>) {
        let cost = RunCache::cost(&run);
        if cost > self.budget {
            return;
        }
        let mut t = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        if t.runs.contains_key(id) {
            return;
        }
        while t.bytes + cost > self.budget {
            let Some(old) = t.order.pop_front() else {
                break;
            };
            if let Some(r) = t.runs.remove(&old) {
                t.bytes -= RunCache::cost(&r);
            }
        }
        t.bytes += cost;
        t.order.push_back(id.to_string());
        t.runs.insert(id.to_string(), run);
    }
}
