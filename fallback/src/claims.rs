//! Work sharing inside an iteration of a CPU swarm: each worker moves and evaluates the particles
//! of its own range front to back, then takes what is left of the other ranges from their backs.
//! A worker on a slower or busier core so moves fewer particles instead of holding every other
//! worker at the barrier. Which worker moves a particle changes no number: a particle's numbers
//! depend on its index only.

use std::marker::PhantomData;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};

/// A range of particle indices that workers claim from: the owner from the front, the others
/// from the back. Front and end share one atomic word, so every index is claimed exactly once.
pub struct ClaimRange(AtomicU64);

#[inline]
fn pack(r: Range<usize>) -> u64 {
    r.start as u64 | (r.end as u64) << 32
}

#[inline]
fn unpack(word: u64) -> Range<usize> {
    (word & 0xFFFF_FFFF) as usize..(word >> 32) as usize
}

impl ClaimRange {
    /// The whole of `r` open for claims.
    pub fn new(r: Range<usize>) -> Self {
        assert!(r.end <= u32::MAX as usize, "particle index past u32");
        Self(AtomicU64::new(pack(r)))
    }

    /// Opens `r` again. Called between barriers, when no worker claims.
    pub fn reset(&self, r: Range<usize>) {
        self.0.store(pack(r), Ordering::Relaxed);
    }

    /// Up to `grain` indices from the front; `None` when the range is empty.
    #[inline]
    pub fn claim_front(&self, grain: usize) -> Option<Range<usize>> {
        self.claim(|r| {
            let take = r.start..(r.start + grain).min(r.end);
            (take.clone(), take.end..r.end)
        })
    }

    /// Up to `grain` indices from the back; `None` when the range is empty.
    #[inline]
    pub fn claim_back(&self, grain: usize) -> Option<Range<usize>> {
        self.claim(|r| {
            let take = r.end.saturating_sub(grain).max(r.start)..r.end;
            (take.clone(), r.start..take.start)
        })
    }

    #[inline]
    fn claim(
        &self,
        split: impl Fn(Range<usize>) -> (Range<usize>, Range<usize>),
    ) -> Option<Range<usize>> {
        // Relaxed suffices: the read-modify-writes of one word are totally ordered, and the
        // particles' data are published by the swarm's barriers.
        let mut word = self.0.load(Ordering::Relaxed);
        loop {
            let r = unpack(word);
            if r.is_empty() {
                return None;
            }
            let (take, rest) = split(r);
            match self.0.compare_exchange_weak(
                word,
                pack(rest),
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => return Some(take),
                Err(now) => word = now,
            }
        }
    }
}

/// The swarm's positions and velocities, shared by the workers of an iteration: a worker
/// touches only the rows of the particles it has claimed (moving them) or owns (between
/// barriers, reading them).
pub struct SwarmRows<'a> {
    x: *mut f32,
    v: *mut f32,
    len: usize,
    dims: usize,
    _rows: PhantomData<&'a mut [f32]>,
}

// SAFETY: the rows are only reached through the unsafe accessors below, whose callers keep
// every row to one worker at a time (claims and barriers); f32 is Send and Sync.
unsafe impl Send for SwarmRows<'_> {}
// SAFETY: as above.
unsafe impl Sync for SwarmRows<'_> {}

impl<'a> SwarmRows<'a> {
    /// Shares `x` and `v` (particles × dims each) for the borrow's lifetime.
    pub fn new(x: &'a mut [f32], v: &'a mut [f32], dims: usize) -> Self {
        assert_eq!(x.len(), v.len(), "positions and velocities differ in size");
        Self {
            x: x.as_mut_ptr(),
            v: v.as_mut_ptr(),
            len: x.len(),
            dims,
            _rows: PhantomData,
        }
    }

    fn span(&self, particles: &Range<usize>) -> (usize, usize) {
        let (start, end) = (particles.start * self.dims, particles.end * self.dims);
        assert!(start <= end && end <= self.len, "particles out of range");
        (start, end - start)
    }

    /// Positions and velocities of `particles`.
    ///
    /// # Safety
    /// No other reference to these rows may exist while the returned ones live: the caller has
    /// claimed the particles (or owns them between barriers).
    #[expect(clippy::mut_from_ref, reason = "disjoint rows handed out under claims")]
    pub unsafe fn rows_mut(&self, particles: Range<usize>) -> (&mut [f32], &mut [f32]) {
        let (start, len) = self.span(&particles);
        // SAFETY: in bounds (checked above); exclusive by the caller's contract.
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.x.add(start), len),
                std::slice::from_raw_parts_mut(self.v.add(start), len),
            )
        }
    }

    /// Positions of `particles`, to read.
    ///
    /// # Safety
    /// No worker may be writing these rows while the returned slice lives (they are read after
    /// the barrier that ends the moves).
    pub unsafe fn positions(&self, particles: Range<usize>) -> &[f32] {
        let (start, len) = self.span(&particles);
        // SAFETY: in bounds (checked above); no writer by the caller's contract.
        unsafe { std::slice::from_raw_parts(self.x.add(start), len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_and_back_claims_take_every_index_once() {
        let r = ClaimRange::new(3..14);
        let mut seen = Vec::new();
        let mut from_front = true;
        loop {
            let got = if from_front {
                r.claim_front(2)
            } else {
                r.claim_back(3)
            };
            let Some(got) = got else { break };
            seen.extend(got);
            from_front = !from_front;
        }
        seen.sort();
        assert_eq!(seen, (3..14).collect::<Vec<_>>());
        r.reset(0..1);
        assert_eq!(r.claim_back(4), Some(0..1));
        assert_eq!(r.claim_front(1), None);
    }

    #[test]
    fn racing_workers_claim_every_index_exactly_once() {
        let r = ClaimRange::new(0..10_000);
        let claimed: Vec<Vec<usize>> = std::thread::scope(|s| {
            let a = s.spawn(|| {
                let mut v = Vec::new();
                while let Some(c) = r.claim_front(1) {
                    v.extend(c);
                }
                v
            });
            let b = s.spawn(|| {
                let mut v = Vec::new();
                while let Some(c) = r.claim_back(7) {
                    v.extend(c);
                }
                v
            });
            vec![a.join().unwrap(), b.join().unwrap()]
        });
        let mut all: Vec<usize> = claimed.concat();
        all.sort();
        assert_eq!(all, (0..10_000).collect::<Vec<_>>());
    }
}
