//! Every shader, as the GPU backend composes it, parses and validates with naga: no adapter
//! needed, so this runs everywhere.

use psonn::backend::gpu::{
    mlp_eval_wgsl, wide_regions, MLP_EVAL_WGSL, PSO_BESTS_WGSL, PSO_UPDATE_WGSL,
};
use psonn::backend::{NARX_SIM_WGSL, SCARA_PID_WGSL};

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
fn mlp_eval_shader_validates() {
    validate("mlp_eval (det_math + mlp_eval)", MLP_EVAL_WGSL);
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

#[test]
fn pso_update_shader_validates() {
    validate(
        "pso_update (det_math + philox + pso_update)",
        PSO_UPDATE_WGSL,
    );
}

#[test]
fn pso_bests_shader_validates() {
    validate("pso_bests", PSO_BESTS_WGSL);
}

#[test]
fn narx_sim_shader_validates() {
    validate("narx_sim (det_math + narx_sim)", NARX_SIM_WGSL);
}

#[test]
fn scara_pid_shader_validates() {
    validate("scara_pid (det_math + scara_pid)", SCARA_PID_WGSL);
}
