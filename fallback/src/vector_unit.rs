//! The processor's vector unit, detected once, and proof types for it.
//!
//! Every vector path of this crate takes a proof that the processor has the features it is
//! compiled for ([`Avx2`], [`Avx512`]); only this module makes one, after detecting the features,
//! so a path that would fault on the processor cannot be reached from safe code. Each path
//! computes the same bits as the scalar text (Rust never contracts `a*b + c`, and `mul_add` is
//! one correctly rounded FMA everywhere), so the unit changes speed, never results.
//!
//! `PSONN_CPU_LEVEL=scalar|avx2|avx512` forces a lower unit than the processor has (for tests and
//! for measuring each path on one machine); a level the processor lacks gives the widest it has.

use std::sync::OnceLock;

/// A vector level, lowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The portable text, as the compiler vectorises it for the baseline target.
    Scalar,
    /// AVX2 and FMA.
    Avx2,
    /// AVX-512 F, VL and DQ (with AVX2 and FMA).
    Avx512,
}

impl Level {
    /// `scalar`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Parses a level's name.
    pub fn parse(text: &str) -> Option<Self> {
        [Level::Scalar, Level::Avx2, Level::Avx512]
            .into_iter()
            .find(|l| l.name() == text)
    }
}

/// Proof that this processor has AVX2 and FMA.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx2 {
    _detected: (),
}

/// Proof that this processor has AVX-512 F, VL and DQ, and AVX2 and FMA.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx512 {
    _detected: (),
}

impl Avx512 {
    /// AVX-512 processors have AVX2 and FMA too.
    pub fn avx2(self) -> Avx2 {
        Avx2 { _detected: () }
    }
}

/// A vector unit to run on: the scalar text, or a proof for a wider one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// The portable text.
    Scalar,
    /// AVX2 and FMA.
    Avx2(Avx2),
    /// AVX-512.
    Avx512(Avx512),
}

impl Unit {
    /// Its level.
    pub fn level(self) -> Level {
        match self {
            Unit::Scalar => Level::Scalar,
            Unit::Avx2(_) => Level::Avx2,
            Unit::Avx512(_) => Level::Avx512,
        }
    }
}

/// How a hot path spells its inner loop: the portable text, or the AVX2 or AVX-512 intrinsics
/// under a proof. Resolved at compile time (each path is its own instance), so the branch costs
/// nothing.
pub trait Spelling: Copy {
    /// The proof of AVX-512, when this spelling uses its intrinsics.
    fn avx512(self) -> Option<Avx512>;
    /// The proof of AVX2, when this spelling uses its intrinsics (AVX-512's spelling does not:
    /// it has its own).
    fn avx2(self) -> Option<Avx2>;
}

/// The portable text.
#[derive(Clone, Copy, Debug)]
pub struct Portable;

impl Spelling for Portable {
    #[inline(always)]
    fn avx512(self) -> Option<Avx512> {
        None
    }
    #[inline(always)]
    fn avx2(self) -> Option<Avx2> {
        None
    }
}

impl Spelling for Avx2 {
    #[inline(always)]
    fn avx512(self) -> Option<Avx512> {
        None
    }
    #[inline(always)]
    fn avx2(self) -> Option<Avx2> {
        Some(self)
    }
}

impl Spelling for Avx512 {
    #[inline(always)]
    fn avx512(self) -> Option<Avx512> {
        Some(self)
    }
    #[inline(always)]
    fn avx2(self) -> Option<Avx2> {
        None
    }
}

/// Runs a hot path written once over its [`Spelling`] on a unit: `on_unit!(unit, spelling =>
/// (name: Type = value, …) -> Output { body })` compiles `body` once per unit, each instance a
/// function with that unit's target features (listed once, here) whose parameters are the
/// named values, so references keep their no-alias facts inside the hot loops; the body and
/// what it calls are `#[inline(always)]`, so the features reach all of it. Every unit computes
/// the same numbers (Rust never contracts `a*b + c`, and `mul_add` is one correctly rounded FMA
/// everywhere).
macro_rules! on_unit {
    ($unit:expr, $spelling:ident => ($($arg:ident: $ty:ty = $value:expr),* $(,)?) -> $out:ty $body:block) => {{
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
        fn on_avx512($spelling: $crate::vector_unit::Avx512 $(, $arg: $ty)*) -> $out $body
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn on_avx2($spelling: $crate::vector_unit::Avx2 $(, $arg: $ty)*) -> $out $body
        #[inline(always)]
        fn on_portable($spelling: $crate::vector_unit::Portable $(, $arg: $ty)*) -> $out $body
        match $unit {
            // SAFETY: a unit's proof exists only where the processor has its features.
            #[cfg(target_arch = "x86_64")]
            $crate::vector_unit::Unit::Avx512(proof) => unsafe { on_avx512(proof $(, $value)*) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            $crate::vector_unit::Unit::Avx2(proof) => unsafe { on_avx2(proof $(, $value)*) },
            _ => on_portable($crate::vector_unit::Portable $(, $value)*),
        }
    }};
}
pub(crate) use on_unit;

/// Every unit this processor has, lowest first (the scalar text always).
pub fn available() -> Vec<Unit> {
    let mut units = vec![Unit::Scalar];
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        if has!("avx2") && has!("fma") {
            units.push(Unit::Avx2(Avx2 { _detected: () }));
            if has!("avx512f") && has!("avx512vl") && has!("avx512dq") {
                units.push(Unit::Avx512(Avx512 { _detected: () }));
            }
        }
    }
    units
}

/// The widest available unit at or below `level`.
pub fn at_most(level: Level) -> Unit {
    available()
        .into_iter()
        .rev()
        .find(|u| u.level() <= level)
        .unwrap_or(Unit::Scalar)
}

/// The environment variable that forces a lower unit.
pub const OVERRIDE: &str = "PSONN_CPU_LEVEL";

/// The `PSONN_CPU_LEVEL` override: None when unset, an error naming the value when unknown.
pub fn requested() -> Result<Option<Level>, String> {
    match std::env::var(OVERRIDE) {
        Err(_) => Ok(None),
        Ok(text) if text.trim().is_empty() => Ok(None),
        Ok(text) => Level::parse(text.trim())
            .map(Some)
            .ok_or_else(|| format!("{OVERRIDE}: expected scalar, avx2 or avx512, got '{text}'")),
    }
}

/// The unit every path of this crate uses: the widest the processor has, or the lower one
/// `PSONN_CPU_LEVEL` names (an unknown name is ignored here; the CPU backend refuses it).
/// Read once per process.
pub fn active() -> Unit {
    static ACTIVE: OnceLock<Unit> = OnceLock::new();
    *ACTIVE.get_or_init(|| at_most(requested().ok().flatten().unwrap_or(Level::Avx512)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_units_are_listed_lowest_first_starting_with_the_scalar_text() {
        let units = available();
        assert_eq!(units[0], Unit::Scalar);
        assert!(units.windows(2).all(|w| w[0].level() < w[1].level()));
        eprintln!(
            "vector units here: {:?}",
            units.iter().map(|u| u.level().name()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_forced_level_gives_the_widest_unit_at_or_below_it() {
        assert_eq!(at_most(Level::Scalar), Unit::Scalar);
        let widest = *available().last().unwrap();
        assert_eq!(at_most(Level::Avx512), widest);
        assert!(at_most(Level::Avx2).level() <= Level::Avx2);
    }

    #[test]
    fn level_names_round_trip() {
        for l in [Level::Scalar, Level::Avx2, Level::Avx512] {
            assert_eq!(Level::parse(l.name()), Some(l));
        }
        assert_eq!(Level::parse("sse2"), None);
    }
}
