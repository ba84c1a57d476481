//! A memo of replays, so that a sampler that rebuilds its state from the
//! whole history at every call (NSGA-II's parent populations, CMA-ES's
//! distribution) pays for the trials it has not seen yet rather than for
//! all of them.
//!
//! A replay is a pure function of the sampler's settings, the space and
//! the history, walked in trial order; its state after the first
//! `consumed` trials depends on those trials alone. A [`Memo`] keeps such
//! states, each under a key (a digest of the settings and the space) and
//! a digest of the trials it consumed. A later call whose history starts
//! with the same trials resumes from the stored state instead of from the
//! first trial, and so returns exactly what a fresh replay would: the
//! memo changes the cost of a call, never its result (the samplers' tests
//! compare the two). A study's suggester calls with a history that has
//! grown by a batch since its last call, so after the first call each
//! replays one or two generations.
//!
//! Checking that the history still starts with the consumed trials costs
//! one pass over their bits (four independent multiply-xor lanes, about
//! one cycle a word): 0.1 ms for 10 000 trials of 30 coordinates, against
//! a replay of 200 generations.

use super::adaptive::Observed;
use std::collections::hash_map::DefaultHasher;
use std::fmt::Debug;
use std::hash::{Hash, Hasher};
use std::sync::Mutex;

/// How many states a memo keeps (one per study being suggested for in
/// this process, in practice): the least recently used goes first.
const SLOTS: usize = 16;

struct Slot<S> {
    key: u64,
    /// The digest of the trials consumed (its count).
    digest: Digest,
    state: S,
    used: u64,
}

/// A state found in a [`Memo`]: the trials it consumed, and their digest
/// (to carry on from in [`Memo::put`]).
pub struct Resumed<S> {
    pub consumed: usize,
    pub state: S,
    pub digest: Digest,
}

/// Replay states by settings and consumed history; see the module's
/// comment.
pub struct Memo<S> {
    slots: Mutex<(u64, Vec<Slot<S>>)>,
    /// Whether the state depends on the trials' coordinates (CMA-ES's
    /// mean and covariance) or only on their outcomes (NSGA-II's parents,
    /// trial indices whose coordinates are read from the history).
    coordinates: bool,
}

impl<S: Clone> Memo<S> {
    /// A memo for states of the trials' coordinates and outcomes
    /// (`coordinates`), or of their outcomes alone.
    pub const fn new(coordinates: bool) -> Self {
        Memo {
            slots: Mutex::new((0, Vec::new())),
            coordinates,
        }
    }

    /// The stored state with the most consumed trials whose trials are
    /// the first of `history`.
    pub fn get(&self, key: u64, history: &[Observed]) -> Option<Resumed<S>> {
        let mut guard = self.slots.lock().unwrap_or_else(|e| e.into_inner());
        let (clock, slots) = &mut *guard;
        *clock += 1;
        let slot = slots
            .iter_mut()
            .filter(|s| s.key == key && s.digest.count() <= history.len())
            .filter(|s| {
                let mut d = Digest::default();
                d.feed(&history[..s.digest.count()], self.coordinates);
                d == s.digest
            })
            .max_by_key(|s| s.digest.count())?;
        slot.used = *clock;
        Some(Resumed {
            consumed: slot.digest.count(),
            state: slot.state.clone(),
            digest: slot.digest,
        })
    }

    /// Keeps `state`, the replay's state after `history[..consumed]`, in
    /// place of the key's earlier one (or of the least recently used).
    /// `from`: the digest of a shorter prefix of `history` (the one
    /// [`Memo::get`] returned), which the digest carries on from.
    pub fn put(
        &self,
        key: u64,
        history: &[Observed],
        consumed: usize,
        state: S,
        from: Option<Digest>,
    ) {
        let consumed = consumed.min(history.len());
        let mut digest = from.filter(|d| d.count() <= consumed).unwrap_or_default();
        digest.feed(&history[digest.count()..consumed], self.coordinates);
        let mut guard = self.slots.lock().unwrap_or_else(|e| e.into_inner());
        let (clock, slots) = &mut *guard;
        *clock += 1;
        let slot = Slot {
            key,
            digest,
            state,
            used: *clock,
        };
        if let Some(old) = slots.iter_mut().find(|s| s.key == key) {
            *old = slot;
        } else if slots.len() < SLOTS {
            slots.push(slot);
        } else if let Some(old) = slots.iter_mut().min_by_key(|s| s.used) {
            *old = slot;
        }
    }

    /// Forgets every state (for tests that time a cold call).
    pub fn clear(&self) {
        self.slots
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .1
            .clear();
    }
}

/// The key of a replay: a digest of everything besides the history that
/// it reads (the sampler's settings and the space, by their `Debug`
/// text, which shows every field and every float exactly).
pub fn key(what: &impl Debug) -> u64 {
    let mut h = DefaultHasher::new();
    format!("{what:?}").hash(&mut h);
    h.finish()
}

/// A 64-bit digest of trials: every coordinate, objective and violation
/// by its bits, and whether the trial failed, in order.
pub fn digest(trials: &[Observed]) -> u64 {
    let mut d = Digest::default();
    d.feed(trials, true);
    d.finish()
}

/// The running state of [`digest`], so that a digest of more trials
/// carries on from one of fewer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Digest {
    lanes: [u64; 4],
    count: usize,
}

impl Default for Digest {
    fn default() -> Self {
        Digest {
            lanes: [1, 2, 3, 4],
            count: 0,
        }
    }
}

const K: [u64; 4] = [
    0x9E37_79B9_7F4A_7C15,
    0xC2B2_AE3D_27D4_EB4F,
    0x1656_67B1_9E37_79F9,
    0xD6E8_FEB8_6659_FD93,
];

#[inline(always)]
fn mix(lane: u64, v: u64, k: u64) -> u64 {
    (lane ^ v).wrapping_mul(k).rotate_left(29)
}

impl Digest {
    /// Trials fed so far.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Feeds the next trials, with their coordinates or without. The
    /// coordinates go four at a time into four independent lanes (so the
    /// multiplications overlap); the rest of a trial (its sizes, the
    /// coordinates past a multiple of four, its objectives or failure,
    /// its violation) into the lanes in a fixed pattern.
    pub fn feed(&mut self, trials: &[Observed], coordinates: bool) {
        let [mut a, mut b, mut c, mut d] = self.lanes;
        for t in trials {
            let x: &[f64] = if coordinates { &t.x } else { &[] };
            let chunks = x.chunks_exact(4);
            let tail = chunks.remainder();
            for q in chunks {
                a = mix(a, q[0].to_bits(), K[0]);
                b = mix(b, q[1].to_bits(), K[1]);
                c = mix(c, q[2].to_bits(), K[2]);
                d = mix(d, q[3].to_bits(), K[3]);
            }
            let failed_or_count = t
                .values
                .as_ref()
                .map_or(u32::MAX as u64, |v| v.len() as u64);
            let sizes = (x.len() as u64) << 32 | failed_or_count;
            a = mix(a, sizes, K[0]);
            b = mix(b, t.violation.to_bits(), K[1]);
            for v in tail {
                c = mix(c, v.to_bits(), K[2]);
            }
            for v in t.values.iter().flatten() {
                d = mix(d, v.to_bits(), K[3]);
            }
        }
        self.lanes = [a, b, c, d];
        self.count += trials.len();
    }

    pub fn finish(&self) -> u64 {
        let mut h = self.count as u64;
        for (lane, k) in self.lanes.iter().zip(K) {
            h = mix(h, *lane, k);
        }
        h ^ (h >> 32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(v: f64) -> Observed {
        Observed {
            x: vec![v, 2.0 * v],
            values: Some(vec![v * v]),
            violation: 0.0,
            margins: Vec::new(),
        }
    }

    #[test]
    fn digests_tell_trials_apart() {
        let a: Vec<Observed> = (0..50).map(|k| trial(k as f64)).collect();
        let mut b = a.clone();
        assert_eq!(digest(&a), digest(&b));
        b.swap(3, 4);
        assert_ne!(digest(&a), digest(&b));
        let mut c = a.clone();
        c[10].values = None;
        assert_ne!(digest(&a), digest(&c));
        let mut d = a.clone();
        d[49].violation = 1e-300;
        assert_ne!(digest(&a), digest(&d));
        assert_ne!(digest(&a[..49]), digest(&a));
        // Carried on, the same as at once.
        let mut carried = Digest::default();
        carried.feed(&a[..17], true);
        carried.feed(&a[17..], true);
        assert_eq!(carried.finish(), digest(&a));
    }

    #[test]
    fn a_state_is_found_only_for_a_history_that_starts_with_its_trials() {
        let memo = Memo::<usize>::new(true);
        let get = |key, h: &[Observed]| memo.get(key, h).map(|r| (r.consumed, r.state));
        let a: Vec<Observed> = (0..20).map(|k| trial(k as f64)).collect();
        memo.put(7, &a, 10, 100, None);
        assert_eq!(get(7, &a), Some((10, 100)));
        assert_eq!(get(7, &a[..10]), Some((10, 100)));
        assert_eq!(get(7, &a[..9]), None);
        assert_eq!(get(8, &a), None);
        let mut b = a.clone();
        b[2].x[0] = 0.5;
        assert_eq!(get(7, &b), None);
        // A memo of outcomes alone does not look at coordinates.
        let outcomes = Memo::<usize>::new(false);
        outcomes.put(7, &a, 10, 100, None);
        assert_eq!(outcomes.get(7, &b).map(|r| r.state), Some(100));
        b[3].violation = 0.5;
        assert!(outcomes.get(7, &b).is_none());
        // A later state of the same key replaces the earlier one, its
        // digest carried on from the earlier one's.
        let from = memo.get(7, &a).map(|r| r.digest);
        memo.put(7, &a, 15, 150, from);
        assert_eq!(get(7, &a[..12]), None);
        assert_eq!(get(7, &a), Some((15, 150)));
        // The least recently used goes when the memo is full.
        for key in 100..100 + SLOTS as u64 {
            memo.put(key, &a, 5, key as usize, None);
        }
        assert_eq!(get(7, &a), None);
        assert_eq!(get(100 + SLOTS as u64 - 1, &a), Some((5, 115)));
    }
}
