//! `deploy/k8s/sweep-job.yaml` parsed and checked for what psonn relies on: an indexed Job whose
//! pods pass the controller's completion index to `--shard` with the Job's completion count,
//! the plan from the ConfigMap it mounts, and a results volume. (Not run on a real Kubernetes
//! here; docs/sweeps.md says so.)

use yaml_rust2::{Yaml, YamlLoader};

fn manifest() -> Vec<Yaml> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/k8s/sweep-job.yaml");
    YamlLoader::load_from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn of_kind<'a>(docs: &'a [Yaml], kind: &str) -> &'a Yaml {
    docs.iter()
        .find(|d| d["kind"].as_str() == Some(kind))
        .unwrap_or_else(|| panic!("no {kind} in the manifest"))
}

#[test]
fn the_job_is_indexed_and_each_pod_runs_the_shard_of_its_completion_index() {
    let docs = manifest();
    let job = of_kind(&docs, "Job");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().unwrap();
    assert!(completions > 0);
    let pod = &spec["template"]["spec"];
    assert_eq!(
        pod["restartPolicy"].as_str(),
        Some("OnFailure"),
        "a failed pod re-runs its shard"
    );
    let container = &pod["containers"][0];
    let command: Vec<&str> = container["args"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    let command = command.join(" ");
    assert!(
        command.starts_with("psonn sweep --config /config/sweep.toml"),
        "{command}"
    );
    assert!(
        command.contains(&format!("--shard \"$JOB_COMPLETION_INDEX/{completions}\"")),
        "the shard count equals completions: {command}"
    );
    assert!(
        command.contains("--out \"/results/shards/$JOB_COMPLETION_INDEX\""),
        "{command}"
    );
    let mounts: Vec<(&str, &str)> = container["volumeMounts"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["name"].as_str().unwrap(),
                m["mountPath"].as_str().unwrap(),
            )
        })
        .collect();
    assert!(mounts.contains(&("config", "/config")) && mounts.contains(&("results", "/results")));
    let volumes = pod["volumes"].as_vec().unwrap();
    let config = volumes
        .iter()
        .find(|v| v["name"].as_str() == Some("config"))
        .unwrap();
    let map_name = config["configMap"]["name"].as_str().unwrap();
    let results = volumes
        .iter()
        .find(|v| v["name"].as_str() == Some("results"))
        .unwrap();
    assert!(results["persistentVolumeClaim"]["claimName"]
        .as_str()
        .is_some());

    let map = of_kind(&docs, "ConfigMap");
    assert_eq!(map["metadata"]["name"].as_str(), Some(map_name));
    let plan = map["data"]["sweep.toml"].as_str().unwrap();
    let parsed: toml::Value = toml::from_str(plan).expect("the plan is TOML");
    assert!(parsed.get("particles").is_some() && parsed.get("hidden").is_some());
}

#[test]
fn the_configmaps_plan_is_a_valid_sweep() {
    let docs = manifest();
    let plan = of_kind(&docs, "ConfigMap")["data"]["sweep.toml"]
        .as_str()
        .unwrap()
        .to_string();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sweep.toml");
    std::fs::write(&path, plan).unwrap();
    let plan = psonn::jobs::sweep::SweepPlan::from_toml(&path).unwrap();
    plan.validate().unwrap();
    let completions = of_kind(&docs, "Job")["spec"]["completions"]
        .as_i64()
        .unwrap() as usize;
    assert!(
        plan.cells().len() >= completions,
        "every shard gets a cell: {} cells, {completions} shards",
        plan.cells().len()
    );
}
