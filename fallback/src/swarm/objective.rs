//! What a swarm minimises: the [`Objective`] trait, and the kernel objectives of a network's
//! fitness and of the SCARA PID criteria.

use crate::mlp_eval::{fitness_chunk, SampleBlocks};
use crate::MlpLayout;

/// A fitness to minimise over a whole swarm. The swarm engine calls it on disjoint chunks of
/// particles from several threads; the result for a particle must depend on its position only.
pub trait Objective: Sync {
    /// Dimension of a particle.
    fn dims(&self) -> usize;
    /// `fitness[i]` for the particle at `positions[i·dims .. (i+1)·dims]`, in f32 (a kernel
    /// twin's arithmetic; a host objective's values rounded).
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]);
    /// The fitness the swarm keeps: by default [`Objective::evaluate`]'s, widened (exact). A
    /// host objective whose values need more than f32 overrides it, and a wrapper forwards it.
    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        widened(self, positions, fitness);
    }
    /// Particles per call that cost about as little each as in a larger call (the swarm hands
    /// out work in such grains).
    fn grain(&self) -> usize {
        1
    }
}

/// Particles whose f32 fitness [`widened`] holds on the stack (more take one allocation).
const WIDEN_ON_STACK: usize = 64;

/// `objective`'s f32 fitness of `positions`, in one call as the swarm made it, widened into
/// `fitness`.
fn widened<O: Objective + ?Sized>(objective: &O, positions: &[f32], fitness: &mut [f64]) {
    let mut stack = [0.0f32; WIDEN_ON_STACK];
    let mut heap = Vec::new();
    let narrow: &mut [f32] = if fitness.len() <= WIDEN_ON_STACK {
        &mut stack[..fitness.len()]
    } else {
        heap.resize(fitness.len(), 0.0);
        &mut heap
    };
    objective.evaluate(positions, narrow);
    for (wide, &n) in fitness.iter_mut().zip(narrow.iter()) {
        *wide = f64::from(n);
    }
}

/// E_T of a network (eqs. 5–6) on a dataset held by the swarm for the whole run.
#[derive(Clone, Debug)]
pub struct MlpObjective {
    /// The network whose parameters the particles are.
    pub layout: MlpLayout,
    /// The (normalised) training samples.
    pub data: SampleBlocks,
}

impl Objective for MlpObjective {
    fn dims(&self) -> usize {
        self.layout.params()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        fitness_chunk(&self.layout, positions, &self.data, fitness);
    }
}

/// Gaing's W(K) of a closed-loop SCARA joint step response (the CPU twin of `scara_pid.wgsl`):
/// each particle is 3 gains in [0, 1], scaled into the problem's box.
#[derive(Clone, Copy, Debug)]
pub struct PidObjective {
    /// The joint, its controller and the weights of W(K).
    pub problem: crate::scara_pid::PidProblem,
}

impl Objective for PidObjective {
    fn dims(&self) -> usize {
        3
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        crate::scara_pid::w_chunk(&self.problem, positions, fitness);
    }

    /// A call simulates [`crate::scara_pid::LANES`] closed loops at once.
    fn grain(&self) -> usize {
        crate::scara_pid::LANES
    }
}

/// A borrowed objective is one too (a backend running a caller's host-side fitness).
impl<T: Objective + ?Sized> Objective for &T {
    fn dims(&self) -> usize {
        (**self).dims()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        (**self).evaluate(positions, fitness)
    }

    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        (**self).evaluate_f64(positions, fitness)
    }

    fn grain(&self) -> usize {
        (**self).grain()
    }
}
