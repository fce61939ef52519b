//! The particle update of eqs. (1)–(2): the CPU twin of `shaders/pso_update.wgsl`.

use crate::det_math::{self, opaque};
use crate::philox::{self, Stream};
use crate::vector_unit::{self, Spelling, Unit};

/// Per-iteration constants of the update, as the shader's uniform block holds them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateCoefficients {
    /// Inertia weight w of this iteration.
    pub inertia: f32,
    /// Cognitive acceleration c1.
    pub c1: f32,
    /// Social acceleration c2.
    pub c2: f32,
    /// Velocity clamp: |v| ≤ v_max per dimension.
    pub v_max: f32,
    /// Lower position bound (−∞ for none).
    pub x_min: f32,
    /// Upper position bound (+∞ for none).
    pub x_max: f32,
    /// What the bounds do to a particle that would pass them.
    pub walls: Walls,
    /// 1 / (x_max − x_min), rounded once ([`Walls::inverse_width`]): periodic walls' turns.
    pub inv_width: f32,
}

/// What a bound does to a particle whose move would take it past the bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Walls {
    /// It stops at the bound and loses that component of its velocity (absorbing walls).
    Absorb,
    /// It stops at the bound and keeps its velocity (pyswarms' `bh_strategy="nearest"`).
    Clamp,
    /// It comes back in from the other side, x − ⌊(x − lo) / (hi − lo)⌋ · (hi − lo), keeping
    /// its velocity (pyswarms' `bh_strategy="periodic"`).
    Periodic,
}

impl Walls {
    /// 1 / (hi − lo) in f32, computed once on the host for both backends (the shaders'
    /// division is not correctly rounded); 0 for unbounded positions.
    pub fn inverse_width(lo: f32, hi: f32) -> f32 {
        let width = f64::from(hi) - f64::from(lo);
        if width.is_finite() && width > 0.0 {
            (1.0 / width) as f32
        } else {
            0.0
        }
    }
}

/// eq. (2)'s bounds: where a particle whose free move ends at `x_free` with velocity `v` ends
/// up, and its velocity then (the shader's `hold`).
#[inline(always)]
pub fn hold(k: &UpdateCoefficients, x_free: f32, v: f32) -> (f32, f32) {
    match k.walls {
        Walls::Absorb => hold_as::<ABSORB>(k, x_free, v),
        Walls::Clamp => hold_as::<CLAMP>(k, x_free, v),
        Walls::Periodic => hold_as::<PERIODIC>(k, x_free, v),
    }
}

/// [`Walls::Absorb`] as a constant of the code: a particle's update is compiled once per kind of
/// wall, each a plain vector loop (a choice inside the loop keeps the compiler from vectorising
/// it).
const ABSORB: u8 = 0;
/// [`Walls::Clamp`] as a constant of the code.
const CLAMP: u8 = 1;
/// [`Walls::Periodic`] as a constant of the code.
const PERIODIC: u8 = 2;

/// [`hold`] for the walls `W`.
#[inline(always)]
fn hold_as<const W: u8>(k: &UpdateCoefficients, x_free: f32, v: f32) -> (f32, f32) {
    let x_held = x_free.clamp(k.x_min, k.x_max);
    match W {
        ABSORB => (x_held, if x_held == x_free { v } else { 0.0 }),
        CLAMP => (x_held, v),
        _ => {
            if x_held == x_free {
                return (x_free, v);
            }
            let width = k.x_max - k.x_min;
            let turns = opaque((x_free - k.x_min) * k.inv_width).floor();
            // Rounding can leave the result a step outside: held in the box.
            let x = (x_free - opaque(turns * width)).clamp(k.x_min, k.x_max);
            (x, v)
        }
    }
}

/// One dimension of one particle under the walls `W` (one of [`ABSORB`], [`CLAMP`],
/// [`PERIODIC`]: a particle's update is compiled once per kind of wall).
///
/// eq. (1): v ← w·v + c1·r1·(pbest − x) + c2·r2·(social − x), clamped to ±v_max;
/// eq. (2): x ← x + v, held in the bounds by the walls ([`hold`]; by default a component stopped
/// by a bound loses its velocity: absorbing walls).
#[inline(always)]
fn update_dimension<const W: u8>(
    k: &UpdateCoefficients,
    x: f32,
    v: f32,
    pbest: f32,
    social: f32,
    r1: f32,
    r2: f32,
) -> (f32, f32) {
    let cognitive = opaque(opaque(k.c1 * r1) * (pbest - x));
    let social = opaque(opaque(k.c2 * r2) * (social - x));
    let v_new = ((opaque(k.inertia * v) + cognitive) + social).clamp(-k.v_max, k.v_max);
    hold_as::<W>(k, x + v_new, v_new)
}

/// Dimension pairs per Philox batch: one vector of counters. A particle's last block takes half
/// a batch when that covers it (51 pairs at 102 dimensions: 3 × 16 + 8, not 4 × 16).
const PAIRS: usize = 16;

/// One block of the update in a fixed-size row of `D` dimensions, so it vectorises like the
/// random numbers; a last, partial block is padded with zeros (computed, then dropped by
/// [`store`]). Whole blocks are copied with a constant length, which the compiler inlines.
#[inline(always)]
fn load<const D: usize>(src: &[f32], base: usize, n: usize) -> [f32; D] {
    let mut row = [0.0; D];
    if n == D {
        row.copy_from_slice(&src[base..base + D]);
    } else {
        row[..n].copy_from_slice(&src[base..base + n]);
    }
    row
}

/// Writes the first `n` values of a block back.
#[inline(always)]
fn store<const D: usize>(row: &[f32; D], dst: &mut [f32], base: usize, n: usize) {
    if n == D {
        dst[base..base + D].copy_from_slice(row);
    } else {
        dst[base..base + n].copy_from_slice(&row[..n]);
    }
}

/// One particle's move: its coefficients, key and counters, and its rows (`x`, `v`: dims values,
/// moved in place, towards its personal best and its social best, global or neighbourhood).
pub struct ParticleRows<'a> {
    /// The update's coefficients.
    pub k: &'a UpdateCoefficients,
    /// The run's Philox key.
    pub key: [u32; 2],
    /// The iteration (1-based).
    pub iteration: u32,
    /// The particle's index.
    pub particle: u32,
    /// Its position.
    pub x: &'a mut [f32],
    /// Its velocity.
    pub v: &'a mut [f32],
    /// Its personal best position.
    pub pbest: &'a [f32],
    /// Its social best position.
    pub social: &'a [f32],
}

/// The Philox words of pairs `first .. first + P` of particle `p` (under an AVX-512 or AVX2
/// spelling by the intrinsics of [`crate::philox_avx512`] or [`crate::philox_avx2`], 16 or 8
/// counters at a time, the same words).
#[inline(always)]
fn update_words<const P: usize, S: Spelling>(
    spelling: S,
    p: &ParticleRows<'_>,
    first: usize,
) -> [[u32; P]; 4] {
    #[cfg(target_arch = "x86_64")]
    if let Some(proof) = spelling.avx512().filter(|_| P <= 16) {
        let words = crate::philox_avx512::philox4x32_10_x16(
            proof,
            first as u32,
            p.particle,
            p.iteration,
            Stream::Update as u32,
            p.key,
        );
        return words.map(|lanes| std::array::from_fn(|t| lanes[t]));
    }
    #[cfg(target_arch = "x86_64")]
    if let Some(proof) = spelling.avx2().filter(|_| P.is_multiple_of(8)) {
        let mut words = [[0; P]; 4];
        for half in (0..P).step_by(8) {
            let eight = crate::philox_avx2::philox4x32_10_x8(
                proof,
                (first + half) as u32,
                p.particle,
                p.iteration,
                Stream::Update as u32,
                p.key,
            );
            for (w, e) in words.iter_mut().zip(eight) {
                w[half..half + 8].copy_from_slice(&e);
            }
        }
        return words;
    }
    let pairs: [u32; P] = std::array::from_fn(|t| (first + t) as u32);
    philox::philox4x32_10_lanes(
        &pairs,
        p.particle,
        p.iteration,
        Stream::Update as u32,
        p.key,
    )
}

/// Pairs `first .. first + P` (dimensions `2·first ..`, `D` = 2P of them): one Philox batch of
/// P counters, then the update of eqs. (1)–(2) over the block.
#[inline(always)]
fn update_block<const P: usize, const D: usize, S: Spelling, const W: u8>(
    spelling: S,
    p: &mut ParticleRows<'_>,
    first: usize,
) {
    let r = update_words::<P, S>(spelling, p, first);
    let mut r1 = [0.0f32; D];
    let mut r2 = [0.0f32; D];
    for t in 0..P {
        r1[2 * t] = philox::unit_f32(r[0][t]);
        r2[2 * t] = philox::unit_f32(r[1][t]);
        r1[2 * t + 1] = philox::unit_f32(r[2][t]);
        r2[2 * t + 1] = philox::unit_f32(r[3][t]);
    }
    let base = 2 * first;
    let n = p.x.len().min(base + D) - base;
    let (mut xs, mut vs) = (load::<D>(p.x, base, n), load::<D>(p.v, base, n));
    let (ps, ss) = (load::<D>(p.pbest, base, n), load::<D>(p.social, base, n));
    for t in 0..D {
        (xs[t], vs[t]) = update_dimension::<W>(p.k, xs[t], vs[t], ps[t], ss[t], r1[t], r2[t]);
    }
    store(&xs, p.x, base, n);
    store(&vs, p.v, base, n);
}

/// The update of one particle. r1, r2 of dimension d come from the Philox draw of pair d/2
/// (see [`philox::Stream`]), whatever the block sizes.
#[inline(always)]
fn update_particle_impl<S: Spelling>(spelling: S, rows: ParticleRows<'_>) {
    match rows.k.walls {
        Walls::Absorb => update_blocks::<S, ABSORB>(spelling, rows),
        Walls::Clamp => update_blocks::<S, CLAMP>(spelling, rows),
        Walls::Periodic => update_blocks::<S, PERIODIC>(spelling, rows),
    }
}

/// [`update_particle_impl`] under the walls `W`.
#[inline(always)]
fn update_blocks<S: Spelling, const W: u8>(spelling: S, mut rows: ParticleRows<'_>) {
    let total = rows.x.len().div_ceil(2);
    let mut first = 0;
    while first < total {
        if total - first > PAIRS / 2 {
            update_block::<PAIRS, { 2 * PAIRS }, S, W>(spelling, &mut rows, first);
            first += PAIRS;
        } else {
            update_block::<{ PAIRS / 2 }, PAIRS, S, W>(spelling, &mut rows, first);
            first += PAIRS / 2;
        }
    }
}

/// A competitive swarm's loser update (Cheng & Jin 2015, eqs. (6)–(7)):
/// v ← r1·v + r2·(x_w − x) + φ·r3·(x̄ − x), clamped to ±v_max; x ← x + v, held in the bounds
/// by the walls as in eq. (2)'s update ([`hold`]).
pub struct Competition<'a> {
    /// v_max and the bounds (the inertia and accelerations are not used).
    pub k: &'a UpdateCoefficients,
    /// φ.
    pub phi: f32,
}

/// The swarm's mean position x̄ from its sum of positions: each sum times the deterministic
/// reciprocal of n, so the shader gets the same bits.
pub fn mean_position(sum: &[f32], n: usize) -> Vec<f32> {
    let inv_n = det_math::rcp(n as f32);
    sum.iter().map(|&s| opaque(s * inv_n)).collect()
}

impl Competition<'_> {
    /// One dimension of the loser.
    #[inline(always)]
    #[expect(clippy::too_many_arguments, reason = "mirrors the shader's function")]
    pub fn dimension(
        &self,
        x: f32,
        v: f32,
        winner: f32,
        mean: f32,
        r1: f32,
        r2: f32,
        r3: f32,
    ) -> (f32, f32) {
        let inertia = opaque(r1 * v);
        let learned = opaque(r2 * (winner - x));
        let social = opaque(opaque(self.phi * r3) * (mean - x));
        let v_new = ((inertia + learned) + social).clamp(-self.k.v_max, self.k.v_max);
        hold(self.k, x + v_new, v_new)
    }

    /// The loser `particle` (index in its swarm) at `iteration` learns from `winner`'s position
    /// and the swarm's `mean` position. r1, r2 of dimension d: the update stream's words
    /// 2·(d mod 2), 2·(d mod 2) + 1 of pair d/2; r3: the competition stream's word d mod 2.
    #[expect(clippy::too_many_arguments, reason = "mirrors the shader's bindings")]
    pub fn learn(
        &self,
        key: [u32; 2],
        iteration: u32,
        particle: u32,
        x: &mut [f32],
        v: &mut [f32],
        winner: &[f32],
        mean: &[f32],
    ) {
        for (pair, ((xs, vs), (ws, ms))) in x
            .chunks_mut(2)
            .zip(v.chunks_mut(2))
            .zip(winner.chunks(2).zip(mean.chunks(2)))
            .enumerate()
        {
            let r = philox::draw(key, Stream::Update, iteration, particle, pair as u32);
            let r3 = philox::draw(key, Stream::Compete, iteration, particle, pair as u32);
            for h in 0..xs.len() {
                (xs[h], vs[h]) = self.dimension(
                    xs[h],
                    vs[h],
                    ws[h],
                    ms[h],
                    philox::unit_f32(r[2 * h]),
                    philox::unit_f32(r[2 * h + 1]),
                    philox::unit_f32(r3[h]),
                );
            }
        }
    }
}

/// Initial position of one particle: uniform in [lo, hi) per dimension (word 2·(d mod 2) of
/// the initial draw of pair d/2).
#[inline(always)]
pub fn initial_position(key: [u32; 2], particle: u32, lo: f32, hi: f32, x: &mut [f32]) {
    initial_row(key, particle, (lo, hi), 0, x);
}

/// Initial velocity of one particle: uniform in [lo, hi) per dimension, from the other words
/// of the draws that placed it (2·(d mod 2) + 1), so its positions stay what they were; at rest
/// (+0 exactly) for (0, 0).
#[inline(always)]
pub fn initial_velocity(key: [u32; 2], particle: u32, range: (f32, f32), v: &mut [f32]) {
    initial_row(key, particle, range, 1, v);
}

/// `row` uniform in [lo, hi) per dimension from word 2·(d mod 2) + `word` of the initial draw
/// of pair d/2.
#[inline(always)]
fn initial_row(key: [u32; 2], particle: u32, (lo, hi): (f32, f32), word: usize, row: &mut [f32]) {
    for (d, r) in row.iter_mut().enumerate() {
        let words = philox::draw(key, Stream::Init, 0, particle, (d / 2) as u32);
        *r = lo + opaque((hi - lo) * philox::unit_f32(words[2 * (d % 2) + word]));
    }
}

/// Moves one particle on the process's vector unit ([`vector_unit::active`]).
pub fn update_particle(rows: ParticleRows<'_>) {
    update_particle_on(vector_unit::active(), rows)
}

/// [`update_particle`] on `unit`; every unit computes the same numbers.
pub fn update_particle_on(unit: Unit, rows: ParticleRows<'_>) {
    vector_unit::on_unit!(unit, spelling => (rows: ParticleRows<'_> = rows) -> () {
        update_particle_impl(spelling, rows)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vector_unit::Portable;

    fn coefficients() -> UpdateCoefficients {
        UpdateCoefficients {
            inertia: 0.5,
            c1: 2.0,
            c2: 2.0,
            v_max: 1.0,
            x_min: f32::NEG_INFINITY,
            x_max: f32::INFINITY,
            walls: Walls::Absorb,
            inv_width: 0.0,
        }
    }

    #[test]
    fn initial_velocities_are_uniform_in_their_range_and_leave_the_positions_as_they_were() {
        let key = philox::key(7);
        let (mut x, mut at_rest, mut v) = ([0.0f32; 5], [1.0f32; 5], [0.0f32; 5]);
        initial_position(key, 3, -1.0, 1.0, &mut x);
        initial_velocity(key, 3, (0.0, 0.0), &mut at_rest);
        assert_eq!(at_rest, [0.0; 5]);
        initial_velocity(key, 3, (-0.25, 0.5), &mut v);
        assert!(v.iter().all(|&vd| (-0.25..0.5).contains(&vd)), "{v:?}");
        // The other words of the same draws: not the positions' numbers, and the positions
        // drawn again are unchanged.
        let mut again = [0.0f32; 5];
        initial_position(key, 3, -1.0, 1.0, &mut again);
        assert_eq!(x, again);
        let scaled: Vec<f32> = x.iter().map(|&xd| -0.25 + 0.375 * (xd + 1.0)).collect();
        assert!(v.iter().zip(&scaled).all(|(a, b)| (a - b).abs() > 1e-6));
    }

    #[test]
    fn velocity_is_clamped_to_v_max() {
        let (x, v) = update_dimension::<ABSORB>(&coefficients(), 0.0, 0.0, 100.0, 100.0, 1.0, 1.0);
        assert_eq!((x, v), (1.0, 1.0));
    }

    #[test]
    fn a_bound_stops_the_particle() {
        let k = UpdateCoefficients {
            x_max: 0.25,
            ..coefficients()
        };
        let (x, v) = update_dimension::<ABSORB>(&k, 0.0, 0.0, 100.0, 100.0, 1.0, 1.0);
        assert_eq!((x, v), (0.25, 0.0));
    }

    fn walls(walls: Walls) -> UpdateCoefficients {
        UpdateCoefficients {
            x_min: -1.0,
            x_max: 3.0,
            walls,
            inv_width: Walls::inverse_width(-1.0, 3.0),
            ..coefficients()
        }
    }

    #[test]
    fn a_clamping_wall_stops_the_particle_and_keeps_its_velocity() {
        assert_eq!(hold(&walls(Walls::Clamp), 3.5, 0.75), (3.0, 0.75));
        assert_eq!(hold(&walls(Walls::Clamp), -2.0, -1.5), (-1.0, -1.5));
        assert_eq!(hold(&walls(Walls::Absorb), 3.5, 0.75), (3.0, 0.0));
    }

    #[test]
    fn a_periodic_wall_brings_the_particle_back_from_the_other_side() {
        let k = walls(Walls::Periodic);
        // Width 4: 3.5 is 0.5 past the top, so 0.5 above the bottom; -2 is 1 below the bottom,
        // so 1 below the top; 9.25 went round twice.
        assert_eq!(hold(&k, 3.5, 0.75), (-0.5, 0.75));
        assert_eq!(hold(&k, -2.0, -1.5), (2.0, -1.5));
        assert_eq!(hold(&k, 9.25, 6.0), (1.25, 6.0));
        assert_eq!(hold(&k, 3.0, 0.5), (3.0, 0.5), "on the bound is inside");
        for x in [-7.3f32, -1.000001, 3.000001, 5.9, 1e6] {
            let (held, _) = hold(&k, x, 0.0);
            assert!((-1.0..=3.0).contains(&held), "{x} → {held}");
        }
    }

    #[test]
    fn every_vector_unit_moves_a_particle_to_the_same_bits_under_every_wall() {
        for walls in [Walls::Absorb, Walls::Clamp, Walls::Periodic] {
            let k = UpdateCoefficients {
                inertia: 0.7,
                v_max: 0.5,
                x_min: -1.0,
                x_max: 1.0,
                walls,
                inv_width: Walls::inverse_width(-1.0, 1.0),
                ..coefficients()
            };
            moves_to_the_same_bits(&k);
        }
    }

    /// Every vector unit moves particles of several sizes under `k` to the portable text's bits.
    fn moves_to_the_same_bits(k: &UpdateCoefficients) {
        let k = *k;
        for dims in [1, 7, 32, 33, 102, 250] {
            let row =
                |s: f32| -> Vec<f32> { (0..dims).map(|d| ((d as f32 + s) * 0.37).sin()).collect() };
            let (pbest, social) = (row(1.0), row(2.0));
            let (mut x, mut v) = (row(3.0), row(4.0));
            let (xp, vp) = (x.clone(), v.clone());
            fn rows<'a>(
                k: &'a UpdateCoefficients,
                x: &'a mut [f32],
                v: &'a mut [f32],
                pbest: &'a [f32],
                social: &'a [f32],
            ) -> ParticleRows<'a> {
                ParticleRows {
                    k,
                    key: [9, 1],
                    iteration: 17,
                    particle: 44,
                    x,
                    v,
                    pbest,
                    social,
                }
            }
            update_particle_impl(Portable, rows(&k, &mut x, &mut v, &pbest, &social));
            let bits = |r: &[f32]| r.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            for unit in vector_unit::available() {
                let (mut xu, mut vu) = (xp.clone(), vp.clone());
                update_particle_on(unit, rows(&k, &mut xu, &mut vu, &pbest, &social));
                assert_eq!(
                    (bits(&xu), bits(&vu)),
                    (bits(&x), bits(&v)),
                    "{dims} dimensions on {:?}",
                    unit.level()
                );
            }
        }
    }

    #[test]
    fn a_particle_at_both_bests_keeps_only_its_inertia() {
        let (x, v) = update_dimension::<ABSORB>(&coefficients(), 0.5, 0.2, 0.5, 0.5, 0.9, 0.1);
        assert_eq!((x, v), (0.6, 0.1));
    }
}
