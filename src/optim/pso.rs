//! PSO configuration, its validation (shared by library, CLI and service) and its translation to
//! the backends' swarm parameters.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use psonn_fallback::swarm::{CLPSO_ACCELERATION, DEFAULT_REFRESH_GAP};
use psonn_fallback::{Inertia, Norm, SwarmParams, Topology, UpdateRule, Walls, MAX_NEAREST};

/// Most particles in one swarm.
pub const MAX_PARTICLES: usize = 100_000_000;
/// Most iterations in one run.
pub const MAX_ITERATIONS: u32 = 100_000_000;
/// Most bytes of swarm state (positions, velocities, personal bests) psonn will allocate.
pub const MAX_SWARM_BYTES: u64 = 16 << 30;

/// How eq. (1) moves a particle (`--velocity`): an inertia weight (fixed or linear), Clerc &
/// Kennedy's constriction, or the competitive swarm optimiser's pairwise rule. Settings and
/// summaries keep calling it `inertia`, their established key.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum VelocityRule {
    /// A fixed w.
    Constant {
        /// w.
        w: f32,
    },
    /// Linearly from `start` to `end` over the run (Shi & Eberhart 1998).
    Linear {
        /// w at the first iteration.
        start: f32,
        /// w at the last iteration.
        end: f32,
    },
    /// Clerc & Kennedy's constriction (2002, type 1″): v ← χ (v + c1 r1 (p − x) + c2 r2 (g − x))
    /// with χ = 2 / (φ − 2 + √(φ² − 4φ)), φ = c1 + c2 > 4 (χ ≈ 0.7298 for c1 = c2 = 2.05). The
    /// update kernel runs it as w = χ with the accelerations multiplied by χ.
    Constriction {
        /// χ, from c1 + c2.
        chi: f32,
    },
    /// The competitive swarm optimiser (Cheng & Jin 2015): random pairs each iteration, the
    /// loser moves v ← r1 v + r2 (x_w − x) + φ r3 (x̄ − x) (a random inertia r1 in place of w;
    /// c1, c2 unused), the winner passes unchanged.
    Competitive {
        /// φ, the pull towards the swarm's mean position.
        phi: f32,
    },
    /// Comprehensive learning (CLPSO, Liang, Qin, Suganthan & Baskar 2006): each dimension
    /// pulled towards the personal best of its own exemplar particle, v_d ← w v_d + c1 r_d
    /// (pbest_{f(d), d} − x_d) (c2 unused), w linear from `start` to `end`; a particle draws new
    /// exemplars after `gap` iterations without a better personal best.
    Comprehensive {
        /// w at the first iteration.
        start: f32,
        /// w at the last iteration.
        end: f32,
        /// The refreshing gap m.
        gap: u32,
    },
}

/// φ of `--velocity competitive` without a value.
pub const DEFAULT_CSO_PHI: f32 = 0.1;
/// Particles per sub-swarm and iterations between regroupings of `--topology dms` without
/// values (Liang & Suganthan 2005).
pub const DEFAULT_DMS: (u32, u32) = (3, 5);

/// Clerc & Kennedy's constriction factor χ for φ = c1 + c2 (> 4).
pub fn constriction_factor(c1: f32, c2: f32) -> f32 {
    let phi = (c1 + c2) as f64;
    (2.0 / (phi - 2.0 + (phi * phi - 4.0 * phi).sqrt())) as f32
}

impl VelocityRule {
    /// Parses `0.9:0.4` (linear) or `0.7` (constant).
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::new(
                "inertia",
                format!("expected W or START:END such as 0.9:0.4, got '{text}'"),
            )
        };
        let num = |s: &str| s.trim().parse::<f32>().map_err(|_| bad());
        match text.split_once(':') {
            Some((a, b)) => Ok(Self::Linear {
                start: num(a)?,
                end: num(b)?,
            }),
            None => Ok(Self::Constant { w: num(text)? }),
        }
    }
}

/// Who a particle follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum TopologyConfig {
    /// gbest: the whole swarm's best.
    Global,
    /// lbest on a ring of particle indices.
    Ring {
        /// Neighbours on each side.
        radius: u32,
    },
    /// lbest on a torus of particle indices: itself, i ± 1 and i ± ⌊√n⌋ (mod n), the von Neumann
    /// neighbourhood of a ⌊√n⌋-wide grid laid along the indices (Kennedy & Mendes 2002).
    #[serde(rename = "von-neumann")]
    VonNeumann,
    /// Itself and 3 informants drawn at random, re-drawn after each iteration that did not
    /// improve the global best (SPSO 2011's adaptive random topology, Clerc 2012).
    Random,
    /// Sub-swarms of `group` particles regrouped at random every `regroup` iterations, global
    /// best in the run's last tenth (DMS-PSO, Liang & Suganthan 2005).
    Dms {
        /// Particles per sub-swarm.
        group: u32,
        /// Iterations between regroupings.
        regroup: u32,
    },
    /// lbest over the `k` particles nearest by the Minkowski `p`-distance of their current
    /// positions, itself included (pyswarms' `LocalBestPSO`), found again every iteration.
    Nearest {
        /// Particles in a neighbourhood, itself included.
        k: u32,
        /// 1 (Manhattan) or 2 (Euclidean).
        p: u32,
    },
}

/// What the bounds do to a particle whose move would take it past them (`--walls`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WallsConfig {
    /// It stops at the bound and loses that component of its velocity (psonn's default).
    #[default]
    Absorb,
    /// It stops at the bound and keeps its velocity (pyswarms' `bh_strategy="nearest"`).
    Clamp,
    /// It comes back in from the other side, keeping its velocity (pyswarms' default,
    /// `bh_strategy="periodic"`).
    Periodic,
}

impl WallsConfig {
    /// Parses `absorb`, `clamp` or `periodic`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "absorb" => Ok(Self::Absorb),
            "clamp" => Ok(Self::Clamp),
            "periodic" => Ok(Self::Periodic),
            _ => Err(ConfigError::new(
                "walls",
                format!("expected absorb, clamp or periodic, got '{text}'"),
            )),
        }
    }
}

/// True for absorbing walls, the default (left out of settings files, which then read as they
/// always did).
fn absorbing(w: &WallsConfig) -> bool {
    *w == WallsConfig::Absorb
}

/// Particles in a neighbourhood and the norm of `--topology nearest` without values.
pub const DEFAULT_NEAREST: (u32, u32) = (3, 2);
/// Most particles of a swarm under `--topology nearest`: every particle measures its distance to
/// every other one each iteration (n² × dims a step).
pub const MAX_NEAREST_PARTICLES: usize = 10_000;

impl TopologyConfig {
    /// Parses `global`, `ring` (with `ring_radius` neighbours a side), `von-neumann`, `random`,
    /// `dms[:GROUP:REGROUP]` (default 3:5) or `nearest[:K[:P]]` (default 3:2).
    pub fn parse(text: &str, ring_radius: u32) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::new(
                "topology",
                format!("expected global, ring, von-neumann, random, dms[:GROUP:REGROUP] (such as dms:3:5) or nearest[:K[:P]] (such as nearest:3:2), got '{text}'"),
            )
        };
        if let Some(rest) = text.strip_prefix("nearest") {
            let mut parts = rest.split(':').skip(1);
            let mut next = |default: u32| match parts.next() {
                None => Ok(default),
                Some(v) => v.trim().parse::<u32>().map_err(|_| bad()),
            };
            if !(rest.is_empty() || rest.starts_with(':')) {
                return Err(bad());
            }
            let k = next(DEFAULT_NEAREST.0)?;
            let p = next(DEFAULT_NEAREST.1)?;
            if parts.next().is_some() {
                return Err(bad());
            }
            return Ok(Self::Nearest { k, p });
        }
        match text {
            "global" => Ok(Self::Global),
            "ring" => Ok(Self::Ring {
                radius: ring_radius,
            }),
            "von-neumann" => Ok(Self::VonNeumann),
            "random" => Ok(Self::Random),
            "dms" => Ok(Self::Dms {
                group: DEFAULT_DMS.0,
                regroup: DEFAULT_DMS.1,
            }),
            _ => {
                let rest = text.strip_prefix("dms:").ok_or_else(bad)?;
                let (g, r) = rest.split_once(':').ok_or_else(bad)?;
                Ok(Self::Dms {
                    group: g.trim().parse().map_err(|_| bad())?,
                    regroup: r.trim().parse().map_err(|_| bad())?,
                })
            }
        }
    }
}

/// The velocity rule `rule` (`inertia`: eq. (1) with `inertia`, default 0.9:0.4;
/// `constriction`: Clerc & Kennedy's χ; `competitive[:PHI]`: Cheng & Jin's CSO) with its
/// accelerations (default 2, or 2.05 under constriction): the inertia setting, c1 and c2.
pub fn velocity_rule(
    rule: &str,
    inertia: Option<&str>,
    c1: Option<f32>,
    c2: Option<f32>,
) -> Result<(VelocityRule, f32, f32), ConfigError> {
    match rule {
        "inertia" => Ok((
            VelocityRule::parse(inertia.unwrap_or("0.9:0.4"))?,
            c1.unwrap_or(2.0),
            c2.unwrap_or(2.0),
        )),
        "constriction" => {
            if inertia.is_some() {
                return Err(ConfigError::new(
                    "inertia",
                    "⟨velocity=constriction⟩ replaces the inertia weight with χ; leave ⟨inertia⟩ out",
                ));
            }
            let (c1, c2) = (c1.unwrap_or(2.05), c2.unwrap_or(2.05));
            let chi = constriction_factor(c1, c2);
            Ok((VelocityRule::Constriction { chi }, c1, c2))
        }
        other if other.starts_with("comprehensive") => comprehensive_rule(other, inertia, c1, c2),
        other => {
            let phi = match other.strip_prefix("competitive") {
                Some("") => DEFAULT_CSO_PHI,
                Some(p) => p
                    .strip_prefix(':')
                    .and_then(|p| p.trim().parse::<f32>().ok())
                    .ok_or_else(|| {
                        ConfigError::new(
                            "velocity",
                            format!("expected competitive or competitive:PHI such as competitive:0.1, got '{other}'"),
                        )
                    })?,
                None => {
                    return Err(ConfigError::new(
                        "velocity",
                        format!("expected inertia, constriction, competitive[:PHI] or comprehensive[:GAP], got '{other}'"),
                    ))
                }
            };
            for (flag, given) in [
                ("inertia", inertia.is_some()),
                ("c1", c1.is_some()),
                ("c2", c2.is_some()),
            ] {
                if given {
                    return Err(ConfigError::new(
                        flag,
                        "⟨velocity=competitive⟩ moves losers by random weights and φ; leave ⟨inertia⟩, ⟨c1⟩ and ⟨c2⟩ out",
                    ));
                }
            }
            Ok((VelocityRule::Competitive { phi }, 2.0, 2.0))
        }
    }
}

/// `comprehensive[:GAP]`: Liang et al.'s CLPSO with its inertia (default 0.9:0.4) and c
/// (`--c1`, default 1.49445); c2 has no part in it.
fn comprehensive_rule(
    rule: &str,
    inertia: Option<&str>,
    c1: Option<f32>,
    c2: Option<f32>,
) -> Result<(VelocityRule, f32, f32), ConfigError> {
    let gap = match &rule["comprehensive".len()..] {
        "" => DEFAULT_REFRESH_GAP,
        tail => tail
            .strip_prefix(':')
            .and_then(|g| g.trim().parse::<u32>().ok())
            .ok_or_else(|| {
                ConfigError::new(
                    "velocity",
                    format!("expected comprehensive or comprehensive:GAP such as comprehensive:7, got '{rule}'"),
                )
            })?,
    };
    if c2.is_some() {
        return Err(ConfigError::new(
            "c2",
            "comprehensive learning has one pull, towards each dimension's exemplar (its c is ⟨c1⟩); leave ⟨c2⟩ out",
        ));
    }
    let (start, end) = match VelocityRule::parse(inertia.unwrap_or("0.9:0.4"))? {
        VelocityRule::Linear { start, end } => (start, end),
        VelocityRule::Constant { w } => (w, w),
        _ => unreachable!("VelocityRule::parse gives a constant or a linear weight"),
    };
    Ok((
        VelocityRule::Comprehensive { start, end, gap },
        c1.unwrap_or(CLPSO_ACCELERATION),
        0.0,
    ))
}

/// A PSO run. Defaults are the paper's: 45 particles, 5000 iterations, c1 = c2 = 2, initial
/// weights uniform in [−1, 1]; inertia 0.9 → 0.4 (Shi & Eberhart 1998).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsoConfig {
    /// Swarm size.
    pub particles: usize,
    /// Iteration limit.
    pub iterations: u32,
    /// Inertia schedule, or the constriction factor.
    pub inertia: VelocityRule,
    /// Cognitive acceleration c1.
    pub c1: f32,
    /// Social acceleration c2.
    pub c2: f32,
    /// Velocity clamp per dimension.
    pub v_max: f32,
    /// Optional position bounds [lo, hi].
    pub bounds: Option<(f32, f32)>,
    /// What the bounds do to a particle that would pass them.
    #[serde(default, skip_serializing_if = "absorbing")]
    pub walls: WallsConfig,
    /// Initial positions uniform in [lo, hi).
    pub init_range: (f32, f32),
    /// Initial velocities uniform in [lo, hi); (0, 0), the paper's: at rest. Left out of
    /// settings files when at rest, so they read as they always did.
    #[serde(default, skip_serializing_if = "at_rest")]
    pub init_velocity: (f32, f32),
    /// gbest, ring or von Neumann lbest.
    pub topology: TopologyConfig,
    /// Stop once the global best E_T is at or below this.
    pub target_error: Option<f32>,
}

impl Default for PsoConfig {
    fn default() -> Self {
        Self {
            particles: 45,
            iterations: 5000,
            inertia: VelocityRule::Linear {
                start: 0.9,
                end: 0.4,
            },
            c1: 2.0,
            c2: 2.0,
            v_max: 0.5,
            bounds: None,
            walls: WallsConfig::Absorb,
            init_range: (-1.0, 1.0),
            init_velocity: (0.0, 0.0),
            topology: TopologyConfig::Global,
            target_error: None,
        }
    }
}

/// True for initial velocities of (0, 0): the swarm starts at rest.
fn at_rest(v: &(f32, f32)) -> bool {
    *v == (0.0, 0.0)
}

fn in_range(field: &str, v: f32, lo: f32, hi: f32, what: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("{what} must be in [{lo}, {hi}], got {v}"),
        ))
    }
}

fn interval(field: &str, (lo, hi): (f32, f32)) -> Result<(), ConfigError> {
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("needs finite LO < HI, got {lo}:{hi}"),
        ))
    }
}

/// Parses `LO:HI`.
pub fn parse_interval(field: &str, text: &str) -> Result<(f32, f32), ConfigError> {
    let bad = || ConfigError::new(field, format!("expected LO:HI such as -1:1, got '{text}'"));
    let (a, b) = text.split_once(':').ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

impl PsoConfig {
    /// Checks every value, and that a swarm of particles of `dims` parameters fits in memory.
    pub fn validate(&self, dims: usize) -> Result<(), ConfigError> {
        if self.particles == 0 || self.particles > MAX_PARTICLES {
            return Err(ConfigError::new(
                "particles",
                format!("must be 1 to {MAX_PARTICLES}, got {}", self.particles),
            ));
        }
        if self.iterations == 0 || self.iterations > MAX_ITERATIONS {
            return Err(ConfigError::new(
                "iterations",
                format!("must be 1 to {MAX_ITERATIONS}, got {}", self.iterations),
            ));
        }
        match self.inertia {
            VelocityRule::Constant { w } => in_range("inertia", w, 0.0, 1.2, "w")?,
            VelocityRule::Linear { start, end } => {
                in_range("inertia", start, 0.0, 1.2, "the start weight")?;
                in_range("inertia", end, 0.0, 1.2, "the end weight")?;
            }
            VelocityRule::Constriction { chi } => {
                let phi = self.c1 + self.c2;
                if phi.is_nan() || phi <= 4.0 {
                    return Err(ConfigError::new(
                        "velocity",
                        format!(
                            "constriction needs c1 + c2 > 4 (Clerc & Kennedy: 2.05 + 2.05), got {} + {}",
                            self.c1, self.c2
                        ),
                    ));
                }
                in_range("velocity", chi, 0.0, 1.0, "the constriction factor χ")?;
            }
            VelocityRule::Comprehensive { start, end, gap } => {
                in_range("inertia", start, 0.0, 1.2, "the start weight")?;
                in_range("inertia", end, 0.0, 1.2, "the end weight")?;
                if gap == 0 || gap > MAX_ITERATIONS {
                    return Err(ConfigError::new(
                        "velocity",
                        format!(
                            "the refreshing gap is 1 to {MAX_ITERATIONS} iterations, got {gap}"
                        ),
                    ));
                }
                if self.topology != TopologyConfig::Global {
                    return Err(ConfigError::new(
                        "topology",
                        "comprehensive learning draws each dimension's exemplar from the whole swarm; it takes no topology (leave ⟨topology=global⟩)",
                    ));
                }
                if self.particles < 2 {
                    return Err(ConfigError::new(
                        "particles",
                        "comprehensive learning learns from other particles: it needs at least 2",
                    ));
                }
                if self.c2 != 0.0 {
                    return Err(ConfigError::new(
                        "c2",
                        format!(
                            "comprehensive learning has one pull (c1); c2 must be 0, got {}",
                            self.c2
                        ),
                    ));
                }
            }
            VelocityRule::Competitive { phi } => {
                in_range("velocity", phi, 0.0, 1.0, "φ of the competitive rule")?;
                if self.topology != TopologyConfig::Global {
                    return Err(ConfigError::new(
                        "topology",
                        "the competitive rule pairs particles at random across the whole swarm; it takes no topology (leave ⟨topology=global⟩)",
                    ));
                }
                if self.particles < 2 {
                    return Err(ConfigError::new(
                        "particles",
                        "the competitive rule pairs particles: it needs at least 2",
                    ));
                }
            }
        }
        // Beyond c1 + c2 = 4 with w < 1 the swarm is outside the usual stability region
        // (Clerc & Kennedy 2002); allow some room but refuse nonsense.
        in_range("c1", self.c1, 0.0, 4.0, "c1")?;
        in_range("c2", self.c2, 0.0, 4.0, "c2")?;
        if self.c1 + self.c2 == 0.0 {
            return Err(ConfigError::new(
                "c1",
                "c1 and c2 are both 0: the particles would never learn",
            ));
        }
        if !(self.v_max.is_finite() && self.v_max > 0.0 && self.v_max <= 1e6) {
            return Err(ConfigError::new(
                "v-max",
                format!("must be in (0, 1e6], got {}", self.v_max),
            ));
        }
        if let Some(b) = self.bounds {
            interval("bounds", b)?;
        } else if self.walls != WallsConfig::Absorb {
            return Err(ConfigError::new(
                "walls",
                "walls are the bounds' (without ⟨bounds⟩ a particle meets none); give ⟨bounds=LO:HI⟩",
            ));
        }
        interval("init-range", self.init_range)?;
        let (v_lo, v_hi) = self.init_velocity;
        if !(v_lo.is_finite() && v_hi.is_finite() && v_lo <= v_hi) {
            return Err(ConfigError::new(
                "init-velocity",
                format!("needs finite LO ≤ HI, got {v_lo}:{v_hi}"),
            ));
        }
        if let TopologyConfig::Ring { radius } = self.topology {
            if radius == 0 || (radius as usize) * 2 >= self.particles.max(2) {
                return Err(ConfigError::new(
                    "ring-radius",
                    format!("must be at least 1 and less than half the swarm ({} particles), got {radius}", self.particles),
                ));
            }
        }
        if let TopologyConfig::Nearest { k, p } = self.topology {
            let most = (MAX_NEAREST as usize).min(self.particles);
            if k == 0 || k as usize > most {
                return Err(ConfigError::new(
                    "topology",
                    format!("a nearest neighbourhood holds 1 to {most} particles (itself included; at most {MAX_NEAREST}, at most the swarm), got {k}"),
                ));
            }
            if p != 1 && p != 2 {
                return Err(ConfigError::new(
                    "topology",
                    format!("the nearest neighbours' distance is p = 1 (Manhattan) or 2 (Euclidean), got {p}"),
                ));
            }
            if self.particles > MAX_NEAREST_PARTICLES {
                return Err(ConfigError::new(
                    "topology",
                    format!("nearest neighbours are measured between every pair of particles each iteration; at most {MAX_NEAREST_PARTICLES} particles, got {}", self.particles),
                ));
            }
        }
        if let TopologyConfig::Dms { group, regroup } = self.topology {
            if group < 2 || group as usize > self.particles {
                return Err(ConfigError::new(
                    "topology",
                    format!(
                        "a dms sub-swarm needs 2 to {} particles (the swarm), got {group}",
                        self.particles
                    ),
                ));
            }
            if regroup == 0 || regroup > MAX_ITERATIONS {
                return Err(ConfigError::new(
                    "topology",
                    format!("dms regroups every 1 to {MAX_ITERATIONS} iterations, got {regroup}"),
                ));
            }
        }
        if let Some(t) = self.target_error {
            if !(t.is_finite() && t >= 0.0) {
                return Err(ConfigError::new(
                    "target-error",
                    format!("must be a finite number ≥ 0, got {t}"),
                ));
            }
        }
        // Comprehensive learners also keep an exemplar per dimension and a stall count.
        let learner_words = match self.inertia {
            VelocityRule::Comprehensive { .. } => 1 + dims as u64,
            _ => 0,
        };
        let bytes = self.particles as u64 * dims as u64 * 4 * 3
            + self.particles as u64 * (8 + 4 * learner_words);
        if bytes > MAX_SWARM_BYTES {
            return Err(ConfigError::new(
                "particles",
                format!(
                    "{} particles × {dims} parameters need {bytes} bytes of swarm state, more than the {MAX_SWARM_BYTES} allowed",
                    self.particles
                ),
            ));
        }
        Ok(())
    }

    /// χ under constriction (the accelerations' factor), else 1.
    fn constriction(&self) -> f32 {
        match self.inertia {
            VelocityRule::Constriction { chi } => chi,
            _ => 1.0,
        }
    }

    /// The backends' parameters for a run from `seed`.
    pub fn swarm_params(&self, seed: u64) -> SwarmParams {
        let (x_min, x_max) = self.bounds.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        SwarmParams {
            particles: self.particles,
            iterations: self.iterations,
            seed,
            inertia: match self.inertia {
                VelocityRule::Constant { w } => Inertia::Constant(w),
                VelocityRule::Linear { start, end } => Inertia::Linear { start, end },
                VelocityRule::Constriction { chi } => Inertia::Constant(chi),
                VelocityRule::Competitive { .. } => Inertia::Constant(0.0),
                VelocityRule::Comprehensive { start, end, .. } => Inertia::Linear { start, end },
            },
            c1: self.c1 * self.constriction(),
            c2: self.c2 * self.constriction(),
            v_max: self.v_max,
            x_min,
            x_max,
            walls: match self.walls {
                WallsConfig::Absorb => Walls::Absorb,
                WallsConfig::Clamp => Walls::Clamp,
                WallsConfig::Periodic => Walls::Periodic,
            },
            init_min: self.init_range.0,
            init_max: self.init_range.1,
            init_velocity: self.init_velocity,
            topology: match self.topology {
                TopologyConfig::Global => Topology::Global,
                TopologyConfig::Ring { radius } => Topology::Ring { radius },
                TopologyConfig::VonNeumann => Topology::VonNeumann,
                TopologyConfig::Random => Topology::Random,
                TopologyConfig::Dms { group, regroup } => {
                    Topology::DynamicMultiSwarm { group, regroup }
                }
                TopologyConfig::Nearest { k, p } => Topology::Nearest {
                    k,
                    norm: if p == 1 {
                        Norm::Manhattan
                    } else {
                        Norm::Euclidean
                    },
                },
            },
            update: match self.inertia {
                VelocityRule::Competitive { phi } => UpdateRule::Competitive { phi },
                VelocityRule::Comprehensive { gap, .. } => {
                    UpdateRule::ComprehensiveLearning { gap }
                }
                _ => UpdateRule::Pso,
            },
            target_fitness: self.target_error,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        PsoConfig::default().validate(102).unwrap();
    }

    #[test]
    fn the_constriction_factor_is_clerc_and_kennedys() {
        assert!((constriction_factor(2.05, 2.05) - 0.729_843_8).abs() < 1e-6);
        let cfg = PsoConfig {
            inertia: VelocityRule::Constriction {
                chi: constriction_factor(2.05, 2.05),
            },
            c1: 2.05,
            c2: 2.05,
            ..Default::default()
        };
        cfg.validate(102).unwrap();
        let p = cfg.swarm_params(1);
        assert_eq!(
            p.inertia,
            Inertia::Constant(constriction_factor(2.05, 2.05))
        );
        assert!((p.c1 - 1.496_18).abs() < 1e-4, "χ·c1 = {}", p.c1);
        let weak = PsoConfig {
            c1: 2.0,
            c2: 2.0,
            ..cfg
        };
        assert_eq!(weak.validate(102).unwrap_err().field, "velocity");
    }

    #[test]
    fn absurd_swarms_are_refused_with_the_reason() {
        let zero = PsoConfig {
            particles: 0,
            ..Default::default()
        };
        assert_eq!(zero.validate(102).unwrap_err().field, "particles");
        let huge = PsoConfig {
            particles: 50_000_000,
            ..Default::default()
        };
        assert!(huge.validate(102).unwrap_err().reason.contains("bytes"));
    }

    #[test]
    fn topologies_parse_with_their_defaults() {
        assert_eq!(
            TopologyConfig::parse("random", 1).unwrap(),
            TopologyConfig::Random
        );
        assert_eq!(
            TopologyConfig::parse("dms", 1).unwrap(),
            TopologyConfig::Dms {
                group: 3,
                regroup: 5
            }
        );
        assert_eq!(
            TopologyConfig::parse("dms:4:10", 1).unwrap(),
            TopologyConfig::Dms {
                group: 4,
                regroup: 10
            }
        );
        for bad in ["dms:4", "dms:x:1", "star"] {
            let e = TopologyConfig::parse(bad, 1).unwrap_err();
            assert!(e.field == "topology" && e.reason.contains(bad), "{e:?}");
        }
    }

    #[test]
    fn dms_groups_must_fit_the_swarm() {
        for (group, regroup) in [(1, 5), (46, 5), (3, 0)] {
            let cfg = PsoConfig {
                topology: TopologyConfig::Dms { group, regroup },
                ..Default::default()
            };
            assert_eq!(cfg.validate(102).unwrap_err().field, "topology");
        }
    }

    #[test]
    fn the_competitive_rule_takes_phi_and_no_topology_or_accelerations() {
        let (rule, _, _) = velocity_rule("competitive", None, None, None).unwrap();
        assert_eq!(
            rule,
            VelocityRule::Competitive {
                phi: DEFAULT_CSO_PHI
            }
        );
        let (rule, _, _) = velocity_rule("competitive:0.25", None, None, None).unwrap();
        assert_eq!(rule, VelocityRule::Competitive { phi: 0.25 });
        assert_eq!(
            velocity_rule("competitive:much", None, None, None)
                .unwrap_err()
                .field,
            "velocity"
        );
        assert_eq!(
            velocity_rule("competitive", None, Some(1.5), None)
                .unwrap_err()
                .field,
            "c1"
        );
        let ring = PsoConfig {
            inertia: rule,
            topology: TopologyConfig::Ring { radius: 1 },
            ..Default::default()
        };
        assert_eq!(ring.validate(102).unwrap_err().field, "topology");
        let wild = PsoConfig {
            inertia: VelocityRule::Competitive { phi: 3.0 },
            ..Default::default()
        };
        assert_eq!(wild.validate(102).unwrap_err().field, "velocity");
        let p = PsoConfig {
            inertia: rule,
            ..Default::default()
        }
        .swarm_params(1);
        assert_eq!(p.update, UpdateRule::Competitive { phi: 0.25 });
    }

    #[test]
    fn inertia_parses_both_forms() {
        assert_eq!(
            VelocityRule::parse("0.7").unwrap(),
            VelocityRule::Constant { w: 0.7 }
        );
        assert_eq!(
            VelocityRule::parse("0.9:0.4").unwrap(),
            VelocityRule::Linear {
                start: 0.9,
                end: 0.4
            }
        );
        assert!(VelocityRule::parse("fast").is_err());
    }
}
