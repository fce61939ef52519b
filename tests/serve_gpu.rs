//! The service on the GPU backend: its warm device runs a job to the same weights as the CPU
//! CLI (bit-identical on Vulkan lavapipe, the CI adapter). Skipped without an adapter, unless
//! PSONN_REQUIRE_GPU=1.

mod common;
mod serve;

use serve::Server;

#[test]
fn a_job_on_the_gpu_service_ends_with_the_cpu_weights() {
    let dir = tempfile::tempdir().unwrap();
    let Some(server) = Server::try_start(dir.path(), "gpu", &[]) else {
        common::skips::no_adapter(
            "the service on the GPU backend",
            "psonn serve --backend gpu did not start",
        );
        return;
    };
    let health = server.get("/v1/health");
    assert_ne!(health["backend"]["kind"], "cpu", "{health}");
    let ids: Vec<i64> = [5, 6]
        .iter()
        .map(|seed| {
            server.submit(&format!(
                r#"{{"kind": "train", "iterations": 120, "seed": {seed}}}"#
            ))
        })
        .collect();
    let bit_identical = health["backend"]["agreement"] == "bit-identical";
    if !bit_identical {
        common::skips::not_here(
            "the CPU's weights: bit identity is promised on Vulkan lavapipe only",
        );
    }
    for (id, seed) in ids.iter().zip([5, 6]) {
        assert_eq!(server.wait_end(*id, 300)["state"], "finished");
        if !bit_identical {
            continue;
        }
        let result = server.get(&format!("/v1/jobs/{id}/result"));
        let out = tempfile::tempdir().unwrap();
        let o = common::psonn()
            .args([
                "train",
                "--backend",
                "cpu",
                "--quiet",
                "--iterations",
                "120",
            ])
            .args(["--seed", &seed.to_string(), "--out"])
            .arg(out.path())
            .output()
            .unwrap();
        assert!(o.status.success());
        let cli: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.path().join("model.json")).unwrap())
                .unwrap();
        assert_eq!(result["model"]["weights"], cli["weights"], "seed {seed}");
        assert_eq!(
            result["summary"]["backend"]["kind"],
            health["backend"]["kind"]
        );
    }
}
