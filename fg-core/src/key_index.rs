//! Positions by key, laid out so that sequential keys stay next to each other in memory.
//!
//! The steps of one kind letter and robot (bits 40-63 of a key) live in a dense run: a
//! table indexed by `step − first`. A key whose run would become more than half empty goes
//! to a hash map instead. A run trims its empty ends, so a sliding window keeps it as long as
//! the window. Lookups of the consecutive poses of a chain then read neighbouring memory,
//! where a hash map scatters them (at 10^5 poses and more, a cache miss each).

use std::collections::VecDeque;

use crate::values::KeyMap;
use crate::Key;

const ABSENT: u32 = u32::MAX;
const STEP_BITS: u32 = 40;
const STEP_MASK: u64 = (1 << STEP_BITS) - 1;
/// A run may hold this many empty slots beyond its entries.
const SLACK: usize = 64;

#[derive(Clone, Debug, Default)]
struct Run {
    first: u64,
    slots: VecDeque<u32>,
    count: usize,
}

impl Run {
    fn slot(&self, step: u64) -> Option<usize> {
        let off = step.checked_sub(self.first)?;
        let s = *self.slots.get(usize::try_from(off).ok()?)?;
        (s != ABSENT).then_some(s as usize)
    }

    /// Grows the run to cover `step` if it stays dense enough; whether `step` is covered.
    fn cover(&mut self, step: u64) -> bool {
        if self.slots.is_empty() {
            self.first = step;
            self.slots.push_back(ABSENT);
            return true;
        }
        let len = self.slots.len() as u64;
        let (new_len, front) = if step < self.first {
            (self.first - step + len, true)
        } else if step - self.first >= len {
            (step - self.first + 1, false)
        } else {
            return true;
        };
        if new_len > (2 * (self.count as u64 + 1)) + SLACK as u64 {
            return false;
        }
        let grow = (new_len - len) as usize;
        if front {
            (0..grow).for_each(|_| self.slots.push_front(ABSENT));
            self.first = step;
        } else {
            self.slots.extend(std::iter::repeat_n(ABSENT, grow));
        }
        true
    }

    fn trim(&mut self) {
        while self.slots.front() == Some(&ABSENT) {
            self.slots.pop_front();
            self.first += 1;
        }
        while self.slots.back() == Some(&ABSENT) {
            self.slots.pop_back();
        }
    }
}

/// A map from [`Key`] to a position (`usize`).
#[derive(Clone, Debug, Default)]
pub struct KeyIndex {
    runs: KeyMap<Run>,
    sparse: KeyMap<usize>,
}

fn split(key: Key) -> (Key, u64) {
    let raw = key.raw();
    // The run's name: the key with its step cleared (a valid key value, used only as a name).
    (Key::from_raw(raw & !STEP_MASK), raw & STEP_MASK)
}

impl KeyIndex {
    pub fn get(&self, key: &Key) -> Option<usize> {
        let (name, step) = split(*key);
        if let Some(p) = self.runs.get(&name).and_then(|r| r.slot(step)) {
            return Some(p);
        }
        match self.sparse.is_empty() {
            true => None,
            false => self.sparse.get(key).copied(),
        }
    }

    pub fn contains_key(&self, key: &Key) -> bool {
        self.get(key).is_some()
    }

    /// Sets the position of `key` (replacing any).
    pub fn insert(&mut self, key: Key, pos: usize) {
        if let Some(p) = self.sparse.get_mut(&key) {
            *p = pos;
            return;
        }
        let (name, step) = split(key);
        let run = self.runs.entry(name).or_default();
        if pos < ABSENT as usize && run.cover(step) {
            let i = (step - run.first) as usize;
            if run.slots[i] == ABSENT {
                run.count += 1;
            }
            run.slots[i] = pos as u32;
        } else {
            if run.slots.is_empty() {
                self.runs.remove(&name);
            }
            self.sparse.insert(key, pos);
        }
    }

    pub fn remove(&mut self, key: &Key) -> Option<usize> {
        let (name, step) = split(*key);
        if let Some(run) = self.runs.get_mut(&name) {
            if let Some(p) = run.slot(step) {
                run.slots[(step - run.first) as usize] = ABSENT;
                run.count -= 1;
                run.trim();
                if run.count == 0 {
                    self.runs.remove(&name);
                }
                return Some(p);
            }
        }
        self.sparse.remove(key)
    }

    pub fn len(&self) -> usize {
        self.runs.values().map(|r| r.count).sum::<usize>() + self.sparse.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
