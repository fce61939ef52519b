//! Every shader in `shaders/` and its CPU twin, in one table: the infrastructure's here, the
//! kernel objectives' from their registry entries ([`crate::backend::KERNELS`]). Each composed
//! module (the swarm's two, [`super::SWARM_MODULES`], and every kernel objective's) states its
//! [`Contract`]: the constants and uniform layouts it shares with the Rust side. The tests below
//! check the tables against the folder and, with naga and no adapter, every module against its
//! contract, so drift between a shader and its twin fails on any machine.

use psonn_fallback::{det_math, philox};

use super::uniforms::{self, Control, SwarmsUniform};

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
        role: "the simulation kernels' series, windows, origin and fitness bindings, and a segment's steps of a window",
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

/// A composed shader module (a shader with the files it includes), as compiled.
#[derive(Clone, Copy, Debug)]
pub struct ShaderModule {
    /// Its name in messages.
    pub name: &'static str,
    /// The composed WGSL source.
    pub source: &'static str,
    /// What it shares with the Rust side.
    pub contract: fn() -> Contract,
}

/// A named constant's value, as the shader and the Rust side both spell it (an `f32` by its
/// bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Constant {
    /// A `u32`.
    U32(u32),
    /// An `f32`'s bits.
    F32(u32),
}

impl Constant {
    /// An `f32` constant.
    pub fn f32(x: f32) -> Self {
        Self::F32(x.to_bits())
    }

    /// A `u32` constant of a size or count.
    pub fn count(x: usize) -> Self {
        Self::U32(x as u32)
    }
}

/// A uniform struct's size and its fields' (name, offset) in declaration order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Bytes.
    pub size: usize,
    /// (field, byte offset).
    pub fields: Vec<(String, usize)>,
}

/// The [`Layout`] of a Rust struct, fields listed in declaration order.
macro_rules! layout_of {
    ($ty:ty; $($field:ident),+ $(,)?) => {
        $crate::backend::gpu::twins::Layout {
            size: ::std::mem::size_of::<$ty>(),
            fields: vec![$((stringify!($field).to_string(), ::std::mem::offset_of!($ty, $field))),+],
        }
    };
}
pub(crate) use layout_of;

/// What a composed module shares with its twin and must spell the same: named constants and
/// the layouts of its uniform structs (the Rust struct uploaded into each).
#[derive(Clone, Debug, Default)]
pub struct Contract {
    /// (name, value) of `const`s.
    pub constants: Vec<(&'static str, Constant)>,
    /// (struct name, the Rust struct's layout).
    pub layouts: Vec<(&'static str, Layout)>,
}

impl Contract {
    /// `det_math.wgsl`'s constants, which every module composes.
    pub fn det_math() -> Self {
        Self::default().constants([
            ("LOG2_E", Constant::f32(det_math::LOG2_E)),
            ("LN2_HI", Constant::f32(det_math::LN2_HI)),
            ("LN2_LO", Constant::f32(det_math::LN2_LO)),
            ("EXP_LIMIT", Constant::f32(det_math::EXP_LIMIT)),
            ("EXPONENT_MAGIC", Constant::f32(det_math::EXPONENT_MAGIC)),
            ("MAGIC_BITS", Constant::U32(det_math::MAGIC_BITS)),
            ("RCP_MAGIC", Constant::U32(det_math::RCP_MAGIC)),
            ("P6", Constant::f32(det_math::EXP_TAYLOR[0])),
            ("P5", Constant::f32(det_math::EXP_TAYLOR[1])),
            ("P4", Constant::f32(det_math::EXP_TAYLOR[2])),
            ("P3", Constant::f32(det_math::EXP_TAYLOR[3])),
            ("P2", Constant::f32(det_math::EXP_TAYLOR[4])),
        ])
    }

    /// `philox.wgsl`'s and `permutation.wgsl`'s constants and `swarm.wgsl`'s control word and
    /// swarms' table, which the swarm's own modules compose beside the math.
    pub fn swarm() -> Self {
        use philox::Stream;
        use psonn_fallback::permutation::Purpose;
        Self::det_math()
            .constants([
                ("PHILOX_M0", Constant::U32(philox::M0)),
                ("PHILOX_M1", Constant::U32(philox::M1)),
                ("PHILOX_W0", Constant::U32(philox::W0)),
                ("PHILOX_W1", Constant::U32(philox::W1)),
                ("STREAM_INIT", Constant::U32(Stream::Init as u32)),
                ("STREAM_UPDATE", Constant::U32(Stream::Update as u32)),
                ("STREAM_PERMUTE", Constant::U32(Stream::Permute as u32)),
                (
                    "STREAM_INFORMANTS",
                    Constant::U32(Stream::Informants as u32),
                ),
                ("STREAM_COMPETE", Constant::U32(Stream::Compete as u32)),
                ("STREAM_EXEMPLAR", Constant::U32(Stream::Exemplar as u32)),
                ("PURPOSE_REGROUP", Constant::U32(Purpose::Regroup as u32)),
                ("PURPOSE_COMPETE", Constant::U32(Purpose::Compete as u32)),
                ("MAX_SWARMS", Constant::count(uniforms::MAX_SWARMS)),
            ])
            .control()
            .layout("Swarms", layout_of!(SwarmsUniform; info))
    }

    /// With `swarm.wgsl`'s control word.
    pub fn control(self) -> Self {
        self.layout(
            "Control",
            layout_of!(Control; iteration, done, gbest_index, gbest_fitness, links),
        )
    }

    /// With these constants.
    pub fn constants<const N: usize>(mut self, more: [(&'static str, Constant); N]) -> Self {
        self.constants.extend(more);
        self
    }

    /// With the uniform struct `name` laid out as `layout`.
    pub fn layout(mut self, name: &'static str, layout: Layout) -> Self {
        self.layouts.push((name, layout));
        self
    }
}

/// Every composed module: the swarm's own and each kernel objective's.
pub fn modules() -> Vec<ShaderModule> {
    let kernels = crate::backend::KERNELS.iter().map(|k| k.module);
    super::SWARM_MODULES.into_iter().chain(kernels).collect()
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use naga::{Expression, Literal, TypeInner};

    use super::{modules, Constant, Layout, ShaderModule, TWINS};
    use crate::backend::KERNELS;

    fn module(source: &str) -> naga::Module {
        naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{}", e.emit_to_string(source)))
    }

    /// The module's named constants that fold to a literal.
    fn constants(m: &naga::Module) -> BTreeMap<String, Constant> {
        m.constants
            .iter()
            .filter_map(|(_, c)| {
                let value = match m.global_expressions[c.init] {
                    Expression::Literal(Literal::U32(v)) => Constant::U32(v),
                    Expression::Literal(Literal::F32(v)) => Constant::F32(v.to_bits()),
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
        Layout {
            size: *span as usize,
            fields,
        }
    }

    /// The mismatches between `module`'s constants, parsed by `parse`, and its contract.
    fn constant_drift(module: &ShaderModule, parse: &dyn Fn(&str) -> naga::Module) -> Vec<String> {
        let found = constants(&parse(module.source));
        (module.contract)()
            .constants
            .into_iter()
            .filter_map(|(name, want)| match found.get(name) {
                Some(got) if *got == want => None,
                got => Some(format!(
                    "{}: {name} is {got:?}, the Rust side {want:?}",
                    module.name
                )),
            })
            .collect()
    }

    fn module_named(name: &str) -> ShaderModule {
        modules().into_iter().find(|m| m.name == name).unwrap()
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
    fn every_module_states_a_contract_and_every_kernel_module_is_registered() {
        let names: Vec<_> = modules().iter().map(|m| m.name).collect();
        assert_eq!(
            names,
            [
                "pso_update",
                "pso_bests",
                "mlp_eval",
                "narx_sim",
                "scara_pid",
                "ss_sim"
            ]
        );
        for k in KERNELS {
            assert_eq!(format!("{}.wgsl", k.module.name), k.twin.shader);
        }
        for m in modules() {
            let contract = (m.contract)();
            assert!(contract.constants.len() >= 12, "{}: no math", m.name);
            assert!(!contract.layouts.is_empty(), "{}: no uniform", m.name);
        }
    }

    #[test]
    fn every_shader_constant_equals_its_rust_twin() {
        let drift: Vec<_> = modules()
            .iter()
            .flat_map(|m| constant_drift(m, &module))
            .collect();
        assert!(drift.is_empty(), "{drift:#?}");
    }

    #[test]
    fn every_uniform_struct_has_the_rust_structs_size_and_field_offsets() {
        for m in modules() {
            let parsed = module(m.source);
            for (name, rust) in (m.contract)().layouts {
                assert_eq!(
                    layout(&parsed, name),
                    rust,
                    "{}: {name} (size, [(field, offset)])",
                    m.name
                );
            }
        }
    }

    #[test]
    fn a_shader_constant_that_drifts_is_caught() {
        let drifted = |source: &str| {
            module(&source.replace("const LANES: u32 = 64u;", "const LANES: u32 = 32u;"))
        };
        let mlp = module_named("mlp_eval");
        let drift = constant_drift(&mlp, &drifted);
        assert_eq!(drift.len(), 1, "{drift:#?}");
        assert!(drift[0].contains("LANES"), "{drift:?}");
        let moved = mlp.source.replace(
            "    gain: f32,\n    zero: u32,",
            "    zero: u32,\n    gain: f32,",
        );
        let (name, rust) = &(mlp.contract)().layouts[0];
        assert_eq!(*name, "EvalParams");
        assert_ne!(&layout(&module(&moved), name), rust);
    }
}
