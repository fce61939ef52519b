//! Swarm checkpoints: the whole state (positions, velocities, personal and global bests,
//! iteration) plus the global-best history, in a checksummed binary file written atomically.
//! Counter-based random numbers make nothing else necessary: a resumed run draws what an
//! uninterrupted one would, on either backend.
//!
//! Layout: `PSONNCK3` (the format's version), u32 header length, JSON header (the global best's
//! f64 bits among it), then little-endian arrays (positions, velocities, personal-best
//! positions: particles × dims f32; personal-best fitness: particles f64, as the swarm keeps
//! it; a comprehensive-learning swarm's stall counts, particles u32, and exemplars, particles ×
//! dims u32; history: f64), then the CRC-32 of everything before it. The header's `learners`
//! (the particles with exemplars: 0, and then left out, or all of them) says whether the
//! learners' arrays are there.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::SwarmState;
use crate::error::{CheckpointError, Error};
use crate::report::output::write_atomic;

/// The format this psonn writes and reads; a checkpoint of another format is refused with its
/// version (no older format is read: the run starts again).
const MAGIC: &[u8; 8] = b"PSONNCK3";
/// What every format's magic starts with.
const MAGIC_STEM: &[u8; 7] = b"PSONNCK";

/// The file name inside a run folder.
pub const FILE: &str = "checkpoint.bin";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    fingerprint: u32,
    particles: usize,
    dims: usize,
    iteration: u32,
    gbest_index: u32,
    gbest_fitness_bits: u64,
    /// The random topology's link epoch (0 for every other topology).
    links: u32,
    /// Particles whose stall counts and exemplars follow (comprehensive learning: all).
    #[serde(default, skip_serializing_if = "is_zero")]
    learners: usize,
    history: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// A saved run.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Identifies the job (configuration and data) it belongs to.
    pub fingerprint: u32,
    /// The swarm.
    pub state: SwarmState,
    /// Global best E_T per iteration so far (index 0: initial).
    pub history: Vec<f64>,
}

fn f32s(v: &[f32], out: &mut Vec<u8>) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

impl Checkpoint {
    /// Writes `path` atomically.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let s = &self.state;
        let particles = s.pbest_fitness.len();
        let header = Header {
            fingerprint: self.fingerprint,
            particles,
            dims: s.positions.len() / particles.max(1),
            iteration: s.iteration,
            gbest_index: s.gbest_index,
            gbest_fitness_bits: s.gbest_fitness.to_bits(),
            links: s.links,
            learners: s.stalls.len(),
            history: self.history.len(),
        };
        let header = crate::report::output::json(&header)?.into_bytes();
        let mut out = Vec::with_capacity(
            16 + header.len() + 12 * s.positions.len() + 8 * (particles + self.history.len()),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        f32s(&s.positions, &mut out);
        f32s(&s.velocities, &mut out);
        f32s(&s.pbest_positions, &mut out);
        for f in &s.pbest_fitness {
            out.extend_from_slice(&f.to_le_bytes());
        }
        for w in s.stalls.iter().chain(&s.exemplars) {
            out.extend_from_slice(&w.to_le_bytes());
        }
        for h in &self.history {
            out.extend_from_slice(&h.to_le_bytes());
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        write_atomic(path, &out)
    }

    /// Reads and checks `path`; refuses it whole unless it is intact and belongs to the job
    /// with `fingerprint`.
    pub fn read(path: &Path, fingerprint: u32) -> Result<Self, Error> {
        let bad = |reason: String| -> Error {
            CheckpointError {
                path: path.to_path_buf(),
                reason,
            }
            .into()
        };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        if bytes.len() < 16 || &bytes[..7] != MAGIC_STEM {
            return Err(bad("not a psonn checkpoint".into()));
        }
        if &bytes[..8] != MAGIC {
            return Err(bad(format!(
                "a checkpoint of format {} (this psonn reads format {}): start the run again",
                char::from(bytes[7]),
                char::from(MAGIC[7])
            )));
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        if crc32fast::hash(body) != u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) {
            return Err(bad(
                "checksum mismatch: the file is damaged or truncated".into()
            ));
        }
        let header_len = u32::from_le_bytes([body[8], body[9], body[10], body[11]]) as usize;
        let header_end = 12usize
            .checked_add(header_len)
            .filter(|&e| e <= body.len())
            .ok_or_else(|| bad("header past the end".into()))?;
        let h: Header = serde_json::from_slice(&body[12..header_end])
            .map_err(|e| bad(format!("header: {e}")))?;
        if h.fingerprint != fingerprint {
            return Err(bad(format!(
                "it belongs to another run (fingerprint {:08x}, this job {:08x}): same flags and data are needed to resume",
                h.fingerprint, fingerprint
            )));
        }
        let (n, d) = (h.particles, h.dims);
        if h.learners != 0 && h.learners != n {
            return Err(bad(format!(
                "{} learners in a swarm of {n} particles",
                h.learners
            )));
        }
        let learner_words = h.learners.checked_mul(d + 1);
        let expected = n
            .checked_mul(d)
            .and_then(|nd| nd.checked_mul(12))
            .and_then(|a| a.checked_add(8 * n))
            .and_then(|a| a.checked_add(4 * learner_words?))
            .and_then(|a| a.checked_add(8 * h.history));
        if expected != Some(body.len() - header_end) {
            return Err(bad("array sizes do not match the header".into()));
        }
        let mut at = header_end;
        let mut take = |count: usize| -> Vec<f32> {
            let v = body[at..at + 4 * count]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            at += 4 * count;
            v
        };
        let positions = take(n * d);
        let velocities = take(n * d);
        let pbest_positions = take(n * d);
        let f64s = |bytes: &[u8]| -> Vec<f64> {
            bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect()
        };
        let pbest_fitness = f64s(&body[at..at + 8 * n]);
        let at = at + 8 * n;
        let words: Vec<u32> = body[at..at + 4 * h.learners * (d + 1)]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let (stalls, exemplars) = words.split_at(h.learners);
        if exemplars.iter().any(|&e| e as usize >= n) {
            return Err(bad("an exemplar index out of range".into()));
        }
        let history = f64s(&body[at + 4 * words.len()..]);
        if h.gbest_index as usize >= n.max(1) {
            return Err(bad("global best index out of range".into()));
        }
        Ok(Self {
            fingerprint,
            state: SwarmState {
                iteration: h.iteration,
                positions,
                velocities,
                pbest_positions,
                pbest_fitness,
                gbest_index: h.gbest_index,
                gbest_fitness: f64::from_bits(h.gbest_fitness_bits),
                links: h.links,
                exemplars: exemplars.to_vec(),
                stalls: stalls.to_vec(),
            },
            history,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            fingerprint: 0xabcd,
            state: SwarmState {
                iteration: 7,
                positions: vec![1.0, 2.0, 3.0, 4.0],
                velocities: vec![0.1, 0.2, 0.3, 0.4],
                pbest_positions: vec![1.5, 2.5, 3.5, 4.5],
                pbest_fitness: vec![0.5, 0.25],
                gbest_index: 1,
                gbest_fitness: 0.25,
                links: 3,
                exemplars: Vec::new(),
                stalls: Vec::new(),
            },
            history: vec![1.0, 0.5, 0.25],
        }
    }

    #[test]
    fn a_comprehensive_learners_checkpoint_keeps_its_exemplars_and_stall_counts() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(FILE);
        let mut learning = sample();
        learning.state.exemplars = vec![1, 0, 1, 1];
        learning.state.stalls = vec![3, 0];
        learning.write(&p).unwrap();
        assert_eq!(Checkpoint::read(&p, 0xabcd).unwrap(), learning);
        // Without learners the header has no `learners` key: the file is format 3's as it was.
        sample().write(&p).unwrap();
        assert!(!String::from_utf8_lossy(&std::fs::read(&p).unwrap()).contains("learners"));
    }

    #[test]
    fn a_checkpoint_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(FILE);
        sample().write(&p).unwrap();
        assert_eq!(Checkpoint::read(&p, 0xabcd).unwrap(), sample());
    }

    #[test]
    fn a_damaged_or_foreign_checkpoint_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(FILE);
        sample().write(&p).unwrap();
        assert!(Checkpoint::read(&p, 0x1234)
            .unwrap_err()
            .to_string()
            .contains("another run"));
        let mut bytes = std::fs::read(&p).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 1;
        std::fs::write(&p, &bytes).unwrap();
        assert!(Checkpoint::read(&p, 0xabcd)
            .unwrap_err()
            .to_string()
            .contains("checksum"));
        std::fs::write(&p, &bytes[..20]).unwrap();
        assert!(Checkpoint::read(&p, 0xabcd).is_err());
        std::fs::write(&p, b"hello").unwrap();
        assert!(Checkpoint::read(&p, 0xabcd)
            .unwrap_err()
            .to_string()
            .contains("not a psonn checkpoint"));
    }
}
