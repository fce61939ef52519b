//! Every shader module, as the GPU backend composes it (the registry's: the swarm's own and every
//! kernel objective's), parses and validates with naga: no adapter needed, so this runs
//! everywhere.

use psonn::backend::gpu::{mlp_eval_wgsl, twins, wide_regions};

fn validate(name: &str, source: &str) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {e:?}"));
}

#[test]
fn every_registered_module_validates() {
    let modules = twins::modules();
    assert_eq!(
        modules.len(),
        6,
        "the swarm's two and every kernel objective's"
    );
    for m in modules {
        validate(m.name, m.source);
    }
}

#[test]
fn mlp_eval_shader_validates_with_wide_activation_arrays() {
    let regions = wide_regions(&[3, 4096, 2]);
    assert_eq!(regions, (64, 4096));
    let source = mlp_eval_wgsl((regions.0, regions.1, 4));
    assert!(
        source.contains("const WIDE_ODD: u32 = 4096u;")
            && source.contains("const WIDE_SAMPLES: u32 = 4u;"),
        "sizes not substituted"
    );
    validate("mlp_eval, wide arrays (64, 4096) x 4 samples", &source);
}
