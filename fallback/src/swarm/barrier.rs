//! The workers' barrier between an iteration's phases.

use std::sync::atomic::{AtomicUsize, Ordering};

/// A barrier that spins briefly before yielding: an iteration of a small swarm takes
/// microseconds, less than a sleeping barrier's wake-up. The spin is kept short because a party
/// that waits longer is usually waiting for a thread that is not running (its core taken, or
/// both threads on one core), and spinning then only delays it. Measured on this project's 2-core
/// VM, 20 runs each of a 20,000-iteration paper-size job, and the paper-run bench
/// (`pso_paper/cpu`): 2^14 rounds: 0.8–1.1 s except six runs of 3–9 s, bench 0.160 s; 2^12:
/// 0.74–0.93 s in all 20, bench 0.175 s; 2^10: 0.71–1.23 s in 32 runs, bench 0.197 s.
pub(super) struct SpinBarrier {
    parties: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
}

/// Spins before each yield of a waiting party.
const SPIN_ROUNDS: u32 = 1 << 12;

impl SpinBarrier {
    pub(super) fn new(parties: usize) -> Self {
        Self {
            parties,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }

    pub(super) fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.parties {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            if spins < SPIN_ROUNDS {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
    }
}
