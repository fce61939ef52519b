//! Who a particle learns from: the topologies and update rules, and the neighbourhoods,
//! informants, pairs and sub-swarms they draw (each from its index and the run's key alone).

use crate::permutation::{Permutation, Purpose};

use super::state::before;
use crate::philox::{self, Stream};

use super::SwarmParams;

/// Who a particle learns from socially.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topology {
    /// Every particle follows the swarm's best (gbest PSO).
    Global,
    /// Particle i follows the best of particles i−radius … i+radius (indices mod n): lbest PSO.
    Ring {
        /// Neighbours on each side.
        radius: u32,
    },
    /// Particle i follows the best of i, i ± 1 and i ± ⌊√n⌋ (indices mod n): the von Neumann
    /// neighbourhood of a ⌊√n⌋-wide grid laid along the indices.
    VonNeumann,
    /// Particle i follows the best of itself and [`INFORMANTS`] particles drawn at random, the
    /// draw renewed after every iteration that did not improve the global best (the adaptive
    /// random topology of SPSO 2011, Clerc 2012).
    Random,
    /// Sub-swarms of `group` particles, regrouped at random every `regroup` iterations; the
    /// last tenth of the run is global-best (DMS-PSO, Liang & Suganthan 2005).
    DynamicMultiSwarm {
        /// Particles per sub-swarm.
        group: u32,
        /// Iterations between regroupings.
        regroup: u32,
    },
    /// Particle i follows the best of its `k` nearest particles, itself included, by the
    /// distance between their current positions (pyswarms' `LocalBestPSO`), found again after
    /// every iteration from the positions just evaluated.
    Nearest {
        /// Particles in each neighbourhood, itself included (1 ≤ k ≤ [`MAX_NEAREST`]).
        k: u32,
        /// The distance.
        norm: Norm,
    },
}

/// The Minkowski distance of [`Topology::Nearest`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Norm {
    /// p = 1: the sum of the coordinates' absolute differences.
    Manhattan,
    /// p = 2: the Euclidean distance.
    Euclidean,
}

/// Most particles in one nearest neighbourhood (the shader keeps them in fixed arrays).
pub const MAX_NEAREST: u32 = 32;

/// What orders particles by their distance from `a`: Σ |a_d − b_d| (Manhattan) or Σ (a_d − b_d)²
/// (Euclidean: the square ranks as the distance does, without a root), summed in dimension
/// order with every term rounded on its own (the shader's `nearness`, whose products go through
/// `opaque` so that no driver fuses them into the sum).
pub fn nearness(a: &[f32], b: &[f32], norm: Norm) -> f32 {
    let mut sum = 0.0f32;
    for (&x, &y) in a.iter().zip(b) {
        let t = x - y;
        sum += match norm {
            Norm::Manhattan => t.abs(),
            Norm::Euclidean => t * t,
        };
    }
    sum
}

/// The `k − 1` particles nearest to particle `i` of `positions` (`dims` a row), nearest first
/// ([`nearness`] in the order of bests: NaN last, ties to the lower index), written to `out`
/// (`k − 1` ≤ [`MAX_NEAREST`] entries). With itself they are its [`Topology::Nearest`]
/// neighbourhood; the shader's `nearest_best` keeps the same sorted list by the same insertions.
pub fn nearest_neighbours(positions: &[f32], dims: usize, i: usize, norm: Norm, out: &mut [u32]) {
    if out.is_empty() {
        return;
    }
    let n = positions.len() / dims.max(1);
    let x = &positions[i * dims..(i + 1) * dims];
    // (nearness, index), widened exactly to the order of bests' f64.
    let nearer = |a: (f32, u32), b: (f32, u32)| {
        before(
            (f64::from(a.0), a.1 as usize),
            (f64::from(b.0), b.1 as usize),
        )
    };
    let mut near = [(f32::NAN, u32::MAX); MAX_NEAREST as usize];
    let near = &mut near[..out.len()];
    let mut kept = 0;
    for j in (0..n).filter(|&j| j != i) {
        let d = (
            nearness(x, &positions[j * dims..(j + 1) * dims], norm),
            j as u32,
        );
        if kept < near.len() {
            kept += 1;
        } else if !nearer(d, near[kept - 1]) {
            continue;
        }
        // Insertion into the sorted list (the last entry, if the list was full, falls off).
        let mut at = kept - 1;
        while at > 0 && nearer(d, near[at - 1]) {
            near[at] = near[at - 1];
            at -= 1;
        }
        near[at] = d;
    }
    for (o, &(_, j)) in out.iter_mut().zip(near.iter()) {
        *o = j;
    }
}

impl Topology {
    /// Entries of each particle's list of nearest particles ([`nearest_neighbours`]): `k − 1`
    /// under [`Topology::Nearest`], none otherwise.
    pub fn nearest_listed(&self) -> usize {
        match *self {
            Self::Nearest { k, .. } => k.saturating_sub(1) as usize,
            _ => 0,
        }
    }
}

/// Informants a particle draws under [`Topology::Random`] (SPSO 2011's K).
pub const INFORMANTS: usize = 3;

/// How the particles move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdateRule {
    /// eqs. (1)–(2): inertia (or constriction), cognitive and social pulls.
    Pso,
    /// The competitive swarm optimiser (Cheng & Jin 2015): each iteration pairs the particles at
    /// random; the loser of each pair (higher E_T) learns from the winner and, with weight
    /// `phi`, from the swarm's mean position; winners pass unchanged. The particles keep no
    /// memory, so a particle's personal best is its position.
    Competitive {
        /// φ, the pull towards the mean position.
        phi: f32,
    },
    /// Comprehensive learning (CLPSO, Liang et al. 2006): each dimension of a particle learns
    /// from the personal best of its exemplar for that dimension (one pull, c1; c2 unused),
    /// the exemplars drawn again after `gap` iterations without a better personal best
    /// ([`super::refresh`]).
    ComprehensiveLearning {
        /// The refreshing gap m.
        gap: u32,
    },
}

impl UpdateRule {
    /// The refreshing gap of comprehensive learning, `None` under every other rule.
    pub fn refresh_gap(&self) -> Option<u32> {
        match *self {
            Self::ComprehensiveLearning { gap } => Some(gap),
            _ => None,
        }
    }
}

/// ⌊√n⌋, at least 1: the von Neumann grid's width (exact in integers, so the shader's twin
/// gets the same).
pub fn von_neumann_width(n: usize) -> usize {
    let mut c = (n as f64).sqrt() as usize;
    while c * c > n {
        c -= 1;
    }
    while (c + 1) * (c + 1) <= n {
        c += 1;
    }
    c.max(1)
}

/// The von Neumann neighbours of particle `i` of `n` (itself first).
pub fn von_neumann_neighbours(i: usize, n: usize) -> [usize; 5] {
    let c = von_neumann_width(n) % n.max(1);
    [
        i,
        (i + n - 1) % n,
        (i + 1) % n,
        (i + n - c) % n,
        (i + c) % n,
    ]
}
/// Particle `i`'s opponent in a competitive iteration: the other index of its pair (positions
/// 2m, 2m + 1 of the iteration's permutation), none for the odd one out.
pub fn opponent(pairs: &Permutation, i: usize, n: usize) -> Option<usize> {
    let mate = pairs.position_of(i as u32) ^ 1;
    ((mate as usize) < n).then(|| pairs.at(mate) as usize)
}

/// Particle `i`'s informants under [`Topology::Random`] at link epoch `links`: itself and
/// [`INFORMANTS`] indices from one Philox draw (word mod n).
pub fn random_informants(key: [u32; 2], i: usize, n: usize, links: u32) -> [usize; 1 + INFORMANTS] {
    let r = philox::philox4x32_10([i as u32, links, 0, Stream::Informants as u32], key);
    [
        i,
        (r[0] % n as u32) as usize,
        (r[1] % n as u32) as usize,
        (r[2] % n as u32) as usize,
    ]
}

/// A dynamic multi-swarm's grouping after `iteration`: the permutation of epoch
/// iteration / regroup, or `None` in the run's last tenth (global-best) and for every other
/// topology.
pub fn regrouping(key: [u32; 2], params: &SwarmParams, iteration: u32) -> Option<Permutation> {
    let Topology::DynamicMultiSwarm { regroup, .. } = params.topology else {
        return None;
    };
    if iteration as u64 * 10 >= params.iterations as u64 * 9 {
        return None;
    }
    Some(Permutation::new(
        params.particles as u32,
        iteration / regroup,
        Purpose::Regroup,
        key,
    ))
}

/// The members of particle `i`'s sub-swarm under the grouping `p`: the `group` consecutive
/// positions of `p` that hold it (fewer in the last group).
pub fn sub_swarm(
    p: &Permutation,
    i: usize,
    n: usize,
    group: u32,
) -> impl Iterator<Item = usize> + '_ {
    let start = p.position_of(i as u32) / group * group;
    let end = (start + group).min(n as u32);
    (start..end).map(|q| p.at(q) as usize)
}
