//! Pages of finished trials kept as the JSON they were first sent as.
//!
//! A finished trial (complete or failed) never changes: the store only
//! moves waiting and running ones. So a full page of finished trials in
//! trial-number order, read from the first row on at a fixed offset and
//! limit, is the same bytes for as long as the study exists (studies are
//! never deleted), while later trials come and go after it. Such pages are
//! kept here and served without reading their rows again: while a study
//! runs, a reader polling `/trials?limit=100` would otherwise parse and
//! write 100 rows of metrics a request (2.35 ms of CPU taken from the
//! trials, the benches/service.sh measure). Pages sorted by a metric, in
//! descending order, short (the study's last rows) or holding an unfinished
//! trial are never kept: any of them can change.
//!
//! Bounded by entries and bytes; past either, the oldest page goes first.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

/// The most pages kept, and their most bytes in all.
const MAX_PAGES: usize = 1024;
const MAX_BYTES: usize = 32 << 20;

/// Which page: study, first row, rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PageKey {
    pub study: i64,
    pub offset: u32,
    pub limit: u32,
}

/// The kept pages: each page's `trials` array as JSON text.
#[derive(Debug)]
pub struct PageCache {
    /// False: nothing is kept (`serve --no-page-cache`).
    enabled: bool,
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    pages: HashMap<PageKey, Arc<str>>,
    order: VecDeque<PageKey>,
    bytes: usize,
}

impl PageCache {
    pub fn new(enabled: bool) -> Self {
        PageCache {
            enabled,
            inner: Mutex::default(),
        }
    }

    pub fn get(&self, key: &PageKey) -> Option<Arc<str>> {
        self.inner
            .lock()
            .expect("page cache")
            .pages
            .get(key)
            .cloned()
    }

    /// Keeps a page (the caller has checked that it is full and finished).
    pub fn put(&self, key: PageKey, trials_json: Arc<str>) {
        if !self.enabled || trials_json.len() > MAX_BYTES / 4 {
            return;
        }
        let mut inner = self.inner.lock().expect("page cache");
        let Inner {
            pages,
            order,
            bytes,
        } = &mut *inner;
        if pages.contains_key(&key) {
            return;
        }
        *bytes += trials_json.len();
        pages.insert(key, trials_json);
        order.push_back(key);
        while pages.len() > MAX_PAGES || *bytes > MAX_BYTES {
            let Some(old) = order.pop_front() else { break };
            if let Some(p) = pages.remove(&old) {
                *bytes -= p.len();
            }
        }
    }

    /// Pages kept and their bytes.
    pub fn size(&self) -> (usize, usize) {
        let inner = self.inner.lock().expect("page cache");
        (inner.pages.len(), inner.bytes)
    }
}

/// The body of a trials page: the same bytes serde writes for
/// [`crate::server::api::studies::TrialPage`], with its `trials` array
/// given as JSON text.
pub fn page_body(total: i64, offset: u32, limit: u32, trials_json: &str) -> String {
    let mut body = String::with_capacity(trials_json.len() + 64);
    body.push_str(&format!(
        r#"{{"total":{total},"offset":{offset},"limit":{limit},"trials":"#
    ));
    body.push_str(trials_json);
    body.push('}');
    body
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_oldest_page_goes_first_past_the_bound() {
        let cache = PageCache::new(true);
        let key = |offset| PageKey {
            study: 1,
            offset,
            limit: 100,
        };
        for k in 0..(MAX_PAGES as u32 + 10) {
            cache.put(key(k), Arc::from("[]"));
        }
        assert_eq!(cache.size(), (MAX_PAGES, 2 * MAX_PAGES));
        assert!(cache.get(&key(9)).is_none());
        assert_eq!(cache.get(&key(10)).as_deref(), Some("[]"));
        // A page already kept is not counted twice.
        cache.put(key(10), Arc::from("[1]"));
        assert_eq!(cache.size(), (MAX_PAGES, 2 * MAX_PAGES));
        assert_eq!(cache.get(&key(10)).as_deref(), Some("[]"));
        let off = PageCache::new(false);
        off.put(key(1), Arc::from("[]"));
        assert_eq!(off.size(), (0, 0));
    }
}
