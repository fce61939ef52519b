//! Comprehensive learning (CLPSO; Liang, Qin, Suganthan & Baskar 2006, IEEE TEC 10(3)): each
//! particle learns, dimension by dimension, from the personal best of an exemplar particle,
//! v_d ← w·v_d + c·r_d·(pbest_{f(d), d} − x_d), so a particle that is good in one dimension
//! teaches it without dragging the others along. The exemplars f(1..D) are drawn again only
//! when the particle's personal best has not improved for `gap` iterations (the refreshing gap
//! m, 7 in the paper).
//!
//! The twin of `exemplar_refresh` in `shaders/pso_bests.wgsl`: every draw is a Philox draw of
//! (dimension, particle, iteration, [`Stream::Exemplar`]), so a refresh depends on the
//! particle's index, the iteration and the personal bests' fitness only.

use std::marker::PhantomData;

use crate::det_math::{self, opaque};
use crate::philox::{self, Stream};

use super::state::before;

/// Iterations without a better personal best before a particle draws new exemplars (the
/// paper's m).
pub const DEFAULT_REFRESH_GAP: u32 = 7;

/// The paper's acceleration c of the exemplar's pull.
pub const CLPSO_ACCELERATION: f32 = 1.494_45;

/// Liang's learning probability of particle `i` (0-based) of `n`:
/// Pc_i = 0.05 + 0.45 · (e^{10 i / (n − 1)} − 1) / (e^{10} − 1), from 0.05 for the first
/// particle to 0.5 for the last, so the swarm holds particles that explore and particles that
/// exploit. Deterministic arithmetic ([`det_math`]), the shader's `learning_probability`.
pub fn learning_probability(i: usize, n: usize) -> f32 {
    if n < 2 {
        return 0.05;
    }
    let t = opaque(10.0 * opaque(i as f32 * det_math::rcp((n - 1) as f32)));
    let grown = det_math::exp::<false>(t) - 1.0;
    let scale = det_math::rcp(det_math::exp::<false>(10.0) - 1.0);
    0.05 + opaque(0.45 * opaque(grown * scale))
}

/// The winner of a tournament between two particles other than `i` (of `n` ≥ 2) drawn from
/// the words `a` and `b`: the lower personal-best fitness in the order of bests.
fn tournament(i: u32, n: u32, (a, b): (u32, u32), fitness: &dyn Fn(usize) -> f64) -> u32 {
    let other = |w: u32| {
        let j = w % (n - 1);
        j + (j >= i) as u32
    };
    let (j1, j2) = (other(a), other(b));
    if before(
        (fitness(j1 as usize), j1 as usize),
        (fitness(j2 as usize), j2 as usize),
    ) {
        j1
    } else {
        j2
    }
}

/// Draws particle `i`'s exemplars for `iteration` into `row` (one particle index per dimension,
/// in the swarm of `n`): for dimension d, with probability [`learning_probability`] the winner
/// of a tournament between two other particles (words 1 and 2 of draw (d, i, iteration)), else
/// `i` itself; if no dimension learns from another particle, one dimension (word 0 of draw
/// (D, i, iteration), mod D) takes a tournament's winner (words 1 and 2 of that draw).
pub fn refresh(
    key: [u32; 2],
    (i, n): (usize, usize),
    iteration: u32,
    fitness: &dyn Fn(usize) -> f64,
    row: &mut [u32],
) {
    let dims = row.len() as u32;
    let pc = learning_probability(i, n);
    let (i, n) = (i as u32, n as u32);
    let mut learns = false;
    for (d, e) in row.iter_mut().enumerate() {
        let r = philox::philox4x32_10([d as u32, i, iteration, Stream::Exemplar as u32], key);
        *e = i;
        if n > 1 && philox::unit_f32(r[0]) < pc {
            *e = tournament(i, n, (r[1], r[2]), fitness);
            learns = true;
        }
    }
    if !learns && n > 1 && dims > 0 {
        let r = philox::philox4x32_10([dims, i, iteration, Stream::Exemplar as u32], key);
        row[(r[0] % dims) as usize] = tournament(i, n, (r[1], r[2]), fitness);
    }
}

/// Each particle's exemplars and stall count, shared by a swarm's workers like its rows
/// ([`crate::claims::SwarmRows`]): a particle's are touched by the worker that moves it (the
/// refresh) and by its owner between barriers (the count).
pub(super) struct Learners<'a> {
    exemplars: *mut u32,
    stalls: *mut u32,
    particles: usize,
    dims: usize,
    _rows: PhantomData<&'a mut [u32]>,
}

// SAFETY: reached only through the unsafe accessor below, whose callers keep each particle to
// one worker at a time (claims and barriers); u32 is Send and Sync.
unsafe impl Send for Learners<'_> {}
// SAFETY: as above.
unsafe impl Sync for Learners<'_> {}

impl<'a> Learners<'a> {
    /// Shares `exemplars` (particles × dims) and `stalls` (particles).
    pub(super) fn new(exemplars: &'a mut [u32], stalls: &'a mut [u32], dims: usize) -> Self {
        assert_eq!(exemplars.len(), stalls.len() * dims, "exemplar table size");
        Self {
            exemplars: exemplars.as_mut_ptr(),
            stalls: stalls.as_mut_ptr(),
            particles: stalls.len(),
            dims,
            _rows: PhantomData,
        }
    }

    /// Particle `i`'s exemplars and stall count.
    ///
    /// # Safety
    /// No other reference to particle `i`'s entries may live meanwhile: the caller has claimed
    /// it, or owns it between barriers.
    #[expect(
        clippy::mut_from_ref,
        reason = "disjoint entries handed out under claims"
    )]
    pub(super) unsafe fn of(&self, i: usize) -> (&mut [u32], &mut u32) {
        assert!(i < self.particles, "particle out of range");
        // SAFETY: in bounds (checked above); exclusive by the caller's contract.
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.exemplars.add(i * self.dims), self.dims),
                &mut *self.stalls.add(i),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_probability_rises_from_five_to_fifty_percent_along_the_swarm() {
        let n = 40;
        assert!((learning_probability(0, n) - 0.05).abs() < 1e-6);
        assert!((learning_probability(n - 1, n) - 0.5).abs() < 1e-5);
        let mid = learning_probability(n / 2, n) as f64;
        let exact = 0.05 + 0.45 * ((10.0 * 20.0 / 39.0f64).exp() - 1.0) / (10.0f64.exp() - 1.0);
        assert!((mid - exact).abs() < 1e-5, "{mid} vs {exact}");
        for i in 1..n {
            assert!(learning_probability(i, n) > learning_probability(i - 1, n));
        }
    }

    #[test]
    fn a_tournament_takes_the_better_of_two_other_particles() {
        let fitness = |j: usize| [5.0, 1.0, 3.0, 0.5][j];
        for a in 0..9 {
            for b in 0..9 {
                let w = tournament(3, 4, (a, b), &fitness);
                assert_ne!(w, 3, "never itself");
                let (j1, j2) = ((a % 3) as usize, (b % 3) as usize);
                assert_eq!(w as usize, if fitness(j1) <= fitness(j2) { j1 } else { j2 });
            }
        }
    }

    #[test]
    fn a_refresh_learns_from_another_particle_in_at_least_one_dimension() {
        let key = philox::key(11);
        let fitness = |j: usize| j as f64;
        for i in 0..30 {
            let mut row = [u32::MAX; 6];
            refresh(key, (i, 30), 4, &fitness, &mut row);
            assert!(row.iter().all(|&e| e < 30));
            assert!(
                row.iter().any(|&e| e as usize != i),
                "particle {i}: {row:?}"
            );
        }
    }

    #[test]
    fn the_last_particles_learn_from_others_more_often_than_the_first() {
        let key = philox::key(3);
        let fitness = |j: usize| j as f64;
        let others = |i: usize| -> usize {
            (0..200)
                .map(|it| {
                    let mut row = [0u32; 10];
                    refresh(key, (i, 50), it, &fitness, &mut row);
                    row.iter().filter(|&&e| e as usize != i).count()
                })
                .sum()
        };
        // Pc 0.05 against 0.5 over 2,000 dimension draws each.
        let (first, last) = (others(0), others(49));
        assert!(first < 300 && last > 800, "{first} vs {last}");
    }
}
