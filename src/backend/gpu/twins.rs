//! Every shader in `shaders/` and its CPU twin, in one table: the infrastructure's here, the
//! kernel objectives' from their registry entries ([`crate::backend::KERNELS`]). The tests below
//! check the tables against the folder and, with naga and no adapter, each composed module's constants and uniform
//! structs against the Rust side, so drift between a shader and its twin fails on any machine.

/// A shader and the CPU code that mirrors its arithmetic.
#[derive(Clone, Copy, Debug)]
pub struct Twin {
    /// The file in `shaders/`.
    pub shader: &'static str,
    /// The twin, as a path from the repository's root (and the items, where one file holds
    /// several twins).
    pub twin: &'static str,
    /// What it computes.
    pub role: &'static str,
}

/// The shaders every objective shares (the math, the random numbers, the update and the bests),
/// with their twins.
pub const TWINS: [Twin; 8] = [
    Twin {
        shader: "det_math.wgsl",
        twin: "fallback/src/det_math.rs",
        role: "deterministic exp, sigmoid and reciprocal, a·b + c in either numerics",
    },
    Twin {
        shader: "philox.wgsl",
        twin: "fallback/src/philox.rs",
        role: "Philox4x32-10 random numbers by counter",
    },
    Twin {
        shader: "permutation.wgsl",
        twin: "fallback/src/permutation.rs",
        role: "keyed permutations: a dynamic multi-swarm's regrouping, a competitive swarm's pairs",
    },
    Twin {
        shader: "swarm.wgsl",
        twin: "src/backend/gpu/uniforms.rs (Control, SwarmsUniform)",
        role: "the swarms' control words and table, shared by the per-particle kernels",
    },
    Twin {
        shader: "series.wgsl",
        twin: "src/backend/objective/series.rs",
        role: "the simulation kernels' series, windows, origin and fitness bindings",
    },
    Twin {
        shader: "order.wgsl",
        twin: "fallback/src/swarm/state.rs (before)",
        role: "the total order of (fitness, index) every argmin uses",
    },
    Twin {
        shader: "pso_update.wgsl",
        twin: "fallback/src/pso_update.rs",
        role: "eqs. (1)–(2): velocity and position update",
    },
    Twin {
        shader: "pso_bests.wgsl",
        twin: "fallback/src/swarm/mod.rs (Worker::run, Worker::social_best, Worker::compete)",
        role: "personal, social and global bests; a competitive swarm's mean; comprehensive learners' exemplars",
    },
];

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::mem::{offset_of, size_of};

    use naga::{Expression, Literal, TypeInner};

    use super::super::kernels::{
        MAX_PRIVATE_WIDTH, MLP_EVAL_WGSL, PSO_BESTS_WGSL, PSO_UPDATE_WGSL,
    };
    use super::super::plan;
    use super::super::uniforms;
    use super::TWINS;
    use crate::backend::objective::{PidParams, SimParams, SsParams, SIM_MAX_HISTORY};
    use crate::backend::{KERNELS, NARX_SIM_WGSL, SCARA_PID_WGSL, SS_SIM_WGSL};
    use psonn_fallback::{det_math, narx_sim, permutation::Purpose, philox, reduce, scara_pid};

    /// A constant's value, as the shader and the Rust side both spell it.
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Value {
        U32(u32),
        F32(u32),
    }

    fn f(x: f32) -> Value {
        Value::F32(x.to_bits())
    }

    fn u(x: usize) -> Value {
        Value::U32(x as u32)
    }

    fn module(source: &str) -> naga::Module {
        naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{}", e.emit_to_string(source)))
    }

    /// The module's named constants that fold to a literal.
    fn constants(m: &naga::Module) -> BTreeMap<String, Value> {
        m.constants
            .iter()
            .filter_map(|(_, c)| {
                let value = match m.global_expressions[c.init] {
                    Expression::Literal(Literal::U32(v)) => Value::U32(v),
                    Expression::Literal(Literal::F32(v)) => Value::F32(v.to_bits()),
                    _ => return None,
                };
                Some((c.name.clone()?, value))
            })
            .collect()
    }

    /// A struct's size and its members' (name, offset), as naga lays it out.
    fn layout(m: &naga::Module, name: &str) -> Layout {
        let ty = m
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"))
            .1;
        let TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        let fields = members
            .iter()
            .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset as usize))
            .collect();
        (*span as usize, fields)
    }

    /// The size and (field, offset) of a Rust struct, in declaration order.
    macro_rules! rust_layout {
        ($ty:ty; $($field:ident),+ $(,)?) => {
            (size_of::<$ty>(), vec![$((stringify!($field).to_string(), offset_of!($ty, $field))),+])
        };
    }

    /// The constants each shader module must hold, with the Rust side's values.
    fn expected_constants() -> Vec<(&'static str, &'static str, &'static str, Value)> {
        let mut all = Vec::new();
        let det_math = [
            ("LOG2_E", f(det_math::LOG2_E)),
            ("LN2_HI", f(det_math::LN2_HI)),
            ("LN2_LO", f(det_math::LN2_LO)),
            ("EXP_LIMIT", f(det_math::EXP_LIMIT)),
            ("EXPONENT_MAGIC", f(det_math::EXPONENT_MAGIC)),
            ("MAGIC_BITS", Value::U32(det_math::MAGIC_BITS)),
            ("RCP_MAGIC", Value::U32(det_math::RCP_MAGIC)),
            ("P6", f(det_math::EXP_TAYLOR[0])),
            ("P5", f(det_math::EXP_TAYLOR[1])),
            ("P4", f(det_math::EXP_TAYLOR[2])),
            ("P3", f(det_math::EXP_TAYLOR[3])),
            ("P2", f(det_math::EXP_TAYLOR[4])),
        ];
        for (module, source) in [
            ("mlp_eval", MLP_EVAL_WGSL),
            ("narx_sim", NARX_SIM_WGSL),
            ("scara_pid", SCARA_PID_WGSL),
            ("ss_sim", SS_SIM_WGSL),
            ("pso_update", PSO_UPDATE_WGSL),
            ("pso_bests", PSO_BESTS_WGSL),
        ] {
            for (name, value) in det_math {
                all.push((module, source, name, value));
            }
        }
        let philox = [
            ("PHILOX_M0", Value::U32(philox::M0)),
            ("PHILOX_M1", Value::U32(philox::M1)),
            ("PHILOX_W0", Value::U32(philox::W0)),
            ("PHILOX_W1", Value::U32(philox::W1)),
            ("STREAM_INIT", Value::U32(philox::Stream::Init as u32)),
            ("STREAM_UPDATE", Value::U32(philox::Stream::Update as u32)),
            ("STREAM_PERMUTE", Value::U32(philox::Stream::Permute as u32)),
            (
                "STREAM_INFORMANTS",
                Value::U32(philox::Stream::Informants as u32),
            ),
            ("STREAM_COMPETE", Value::U32(philox::Stream::Compete as u32)),
            (
                "STREAM_EXEMPLAR",
                Value::U32(philox::Stream::Exemplar as u32),
            ),
            ("PURPOSE_REGROUP", Value::U32(Purpose::Regroup as u32)),
            ("PURPOSE_COMPETE", Value::U32(Purpose::Compete as u32)),
            ("MAX_SWARMS", u(uniforms::MAX_SWARMS)),
        ];
        for (module, source) in [
            ("pso_update", PSO_UPDATE_WGSL),
            ("pso_bests", PSO_BESTS_WGSL),
        ] {
            for (name, value) in philox {
                all.push((module, source, name, value));
            }
        }
        all.extend([
            ("mlp_eval", MLP_EVAL_WGSL, "LANES", u(reduce::LANES)),
            ("mlp_eval", MLP_EVAL_WGSL, "SEGMENT", u(reduce::SEGMENT)),
            ("mlp_eval", MLP_EVAL_WGSL, "MAX_WIDTH", u(MAX_PRIVATE_WIDTH)),
            ("narx_sim", NARX_SIM_WGSL, "MAX_WIDTH", u(MAX_PRIVATE_WIDTH)),
            ("narx_sim", NARX_SIM_WGSL, "MAX_HISTORY", u(SIM_MAX_HISTORY)),
            ("narx_sim", NARX_SIM_WGSL, "BAND_LO", f(narx_sim::BAND.0)),
            ("narx_sim", NARX_SIM_WGSL, "BAND_HI", f(narx_sim::BAND.1)),
            ("ss_sim", SS_SIM_WGSL, "MAX_WIDTH", u(MAX_PRIVATE_WIDTH)),
            ("ss_sim", SS_SIM_WGSL, "BAND_LO", f(narx_sim::BAND.0)),
            ("ss_sim", SS_SIM_WGSL, "BAND_HI", f(narx_sim::BAND.1)),
            (
                "ss_sim",
                SS_SIM_WGSL,
                "STATE_BOUND",
                f(psonn_fallback::ss_sim::STATE_BOUND),
            ),
            (
                "scara_pid",
                SCARA_PID_WGSL,
                "W_DEGENERATE",
                f(scara_pid::W_DEGENERATE),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "REDUCE_LANES",
                u(plan::GBEST_LANES),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "NO_PARTICLE",
                Value::U32(u32::MAX),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "TOPOLOGY_RING",
                Value::U32(plan::TOPOLOGY_RING),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "TOPOLOGY_VON_NEUMANN",
                Value::U32(plan::TOPOLOGY_VON_NEUMANN),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "TOPOLOGY_RANDOM",
                Value::U32(plan::TOPOLOGY_RANDOM),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "TOPOLOGY_DMS",
                Value::U32(plan::TOPOLOGY_DMS),
            ),
            (
                "pso_update",
                PSO_UPDATE_WGSL,
                "WALLS_CLAMP",
                Value::U32(plan::WALLS_CLAMP),
            ),
            (
                "pso_update",
                PSO_UPDATE_WGSL,
                "WALLS_PERIODIC",
                Value::U32(plan::WALLS_PERIODIC),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "TOPOLOGY_NEAREST",
                Value::U32(plan::TOPOLOGY_NEAREST),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "MAX_NEAREST",
                Value::U32(psonn_fallback::MAX_NEAREST),
            ),
        ]);
        all
    }

    /// The mismatches between the shaders' constants and `expected`.
    fn constant_drift(
        expected: &[(&str, &str, &str, Value)],
        parse: &dyn Fn(&str) -> naga::Module,
    ) -> Vec<String> {
        let mut drift = Vec::new();
        for (module, source, name, want) in expected {
            match constants(&parse(source)).get(*name) {
                Some(got) if got == want => {}
                got => drift.push(format!(
                    "{module}: {name} is {got:?}, the Rust side {want:?}"
                )),
            }
        }
        drift
    }

    /// A struct's size and its fields' (name, offset) in order.
    type Layout = (usize, Vec<(String, usize)>);

    /// Every uniform and control struct: (module, source, struct, the Rust layout).
    fn expected_layouts() -> Vec<(&'static str, &'static str, &'static str, Layout)> {
        use uniforms::*;
        let control = || rust_layout!(Control; iteration, done, gbest_index, gbest_fitness, links);
        vec![
            (
                "mlp_eval",
                MLP_EVAL_WGSL,
                "EvalParams",
                rust_layout!(EvalParams; particles, first_particle, dims, samples, weight_layers,
                    out_sigmoid, gain, zero, layers),
            ),
            ("mlp_eval", MLP_EVAL_WGSL, "Control", control()),
            (
                "pso_update",
                PSO_UPDATE_WGSL,
                "UpdateParams",
                rust_layout!(UpdateParams; particles, dims, pairs, global_topology,
                    first_particle, gathered, zero, inertia_slots, c1, c2, v_max, x_min, x_max,
                    competitive, phi, walls, inv_width, learning, pad1, pad2),
            ),
            ("pso_update", PSO_UPDATE_WGSL, "Control", control()),
            (
                "pso_update",
                PSO_UPDATE_WGSL,
                "Swarms",
                rust_layout!(SwarmsUniform; info),
            ),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "BestsParams",
                rust_layout!(BestsParams; particles, dims, total_iterations, history_slots,
                    radius, has_target, target_fitness, swarms, first_particle, advance, blocked,
                    blocks, topology, group, regroup, competitive, neighbours, manhattan, zero,
                    refresh_gap),
            ),
            ("pso_bests", PSO_BESTS_WGSL, "Control", control()),
            (
                "pso_bests",
                PSO_BESTS_WGSL,
                "Swarms",
                rust_layout!(SwarmsUniform; info),
            ),
            (
                "narx_sim",
                NARX_SIM_WGSL,
                "SimParams",
                rust_layout!(SimParams; particles, first_particle, dims, weight_layers,
                    out_sigmoid, gain, zero, nu, ny, delay, inputs, outputs, windows, len, linear,
                    pad1, layers),
            ),
            (
                "ss_sim",
                SS_SIM_WGSL,
                "SsParams",
                rust_layout!(SsParams; particles, first_particle, dims, states, inputs, outputs,
                    hidden, lags, gain, zero, windows, len, pad0, pad1, pad2, pad3),
            ),
            (
                "scara_pid",
                SCARA_PID_WGSL,
                "PidParams",
                rust_layout!(PidParams; particles, control_every, periods, zero, inv_inertia,
                    torque_constant, damping, back_emf, resistance, inv_inductance, v_max, step,
                    dt, dtc, inv_dtc, w_overshoot, w_time, filter_alpha, anti_windup,
                    first_particle, gain_min, gain_span),
            ),
        ]
    }

    #[test]
    fn the_table_names_every_shader_once_and_every_twin_exists() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut on_disk: Vec<String> = std::fs::read_dir(root.join("shaders"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".wgsl"))
            .collect();
        on_disk.sort();
        let kernels: Vec<_> = KERNELS.iter().map(|k| k.twin).collect();
        let every = TWINS.iter().chain(&kernels);
        let mut listed: Vec<String> = every.clone().map(|t| t.shader.to_string()).collect();
        listed.sort();
        assert_eq!(listed, on_disk, "the tables and shaders/ differ");
        for t in every {
            let file = t.twin.split_whitespace().next().unwrap();
            assert!(root.join(file).is_file(), "{}: no twin {file}", t.shader);
            let text = std::fs::read_to_string(root.join("shaders").join(t.shader)).unwrap();
            assert!(!text.trim().is_empty(), "{}", t.shader);
        }
    }

    #[test]
    fn every_shader_constant_equals_its_rust_twin() {
        let drift = constant_drift(&expected_constants(), &module);
        assert!(drift.is_empty(), "{drift:#?}");
    }

    #[test]
    fn every_uniform_struct_has_the_rust_structs_size_and_field_offsets() {
        for (module_name, source, name, rust) in expected_layouts() {
            let wgsl = layout(&module(source), name);
            assert_eq!(
                wgsl, rust,
                "{module_name}: {name} (size, [(field, offset)])"
            );
        }
    }

    #[test]
    fn a_shader_constant_that_drifts_is_caught() {
        let drifted = |source: &str| {
            module(&source.replace("const LANES: u32 = 64u;", "const LANES: u32 = 32u;"))
        };
        let drift = constant_drift(&expected_constants(), &drifted);
        assert_eq!(drift.len(), 1, "{drift:#?}");
        assert!(drift[0].contains("LANES"), "{drift:?}");
        let moved = MLP_EVAL_WGSL.replace(
            "    gain: f32,\n    zero: u32,",
            "    zero: u32,\n    gain: f32,",
        );
        let (_, _, _, rust) = &expected_layouts()[0];
        assert_ne!(&layout(&module(&moved), "EvalParams"), rust);
    }
}
