//! `deploy/k8s/` read against the Kubernetes Job API's rules and what psonn relies on: an
//! indexed Job whose pods pass the completion index to `--shard` with the Job's completion
//! count, retried per index with `restartPolicy: Never` (which `backoffLimitPerIndex` and
//! `podFailurePolicy` require), one thread per requested CPU, a ReadWriteMany claim that the
//! manifest defines, and a merge Job over the same claim; and the `Containerfile`'s shape.
//! Nothing here runs Kubernetes or pulls a base image (no registry is reachable from these
//! machines), so docs/sweeps.md says the manifests and the image are checked, not run.

use yaml_rust2::{Yaml, YamlLoader};

fn manifest(name: &str) -> Vec<Yaml> {
    let path = format!("{}/deploy/k8s/{name}", env!("CARGO_MANIFEST_DIR"));
    YamlLoader::load_from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn of_kind<'a>(docs: &'a [Yaml], kind: &str) -> &'a Yaml {
    docs.iter()
        .find(|d| d["kind"].as_str() == Some(kind))
        .unwrap_or_else(|| panic!("no {kind} in the manifest"))
}

/// The text of a container's `sh -c` command.
fn command(container: &Yaml) -> String {
    let words: Vec<&str> = container["args"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    words.join(" ")
}

/// A container's environment variable.
fn env<'a>(container: &'a Yaml, name: &str) -> &'a Yaml {
    container["env"]
        .as_vec()
        .unwrap()
        .iter()
        .find(|e| e["name"].as_str() == Some(name))
        .unwrap_or_else(|| panic!("no {name} in the container's env"))
}

/// The claim a pod mounts as `results`.
fn results_claim(pod: &Yaml) -> String {
    pod["volumes"]
        .as_vec()
        .unwrap()
        .iter()
        .find(|v| v["name"].as_str() == Some("results"))
        .and_then(|v| v["persistentVolumeClaim"]["claimName"].as_str())
        .expect("a results claim")
        .to_string()
}

#[test]
fn the_job_is_indexed_and_each_pod_runs_the_shard_of_its_completion_index() {
    let docs = manifest("sweep-job.yaml");
    let job = of_kind(&docs, "Job");
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().unwrap();
    assert!(completions > 0);
    assert_eq!(spec["parallelism"].as_i64(), Some(completions));
    let container = &spec["template"]["spec"]["containers"][0];
    let command = command(container);
    assert!(
        command.starts_with("psonn sweep --config /config/sweep.toml"),
        "{command}"
    );
    assert!(
        command.contains("--shard \"$JOB_COMPLETION_INDEX/$PSONN_SHARDS\""),
        "{command}"
    );
    assert_eq!(
        env(container, "PSONN_SHARDS")["value"].as_str(),
        Some(completions.to_string().as_str()),
        "the shard count equals completions"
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
    let pod = &spec["template"]["spec"];
    let config = pod["volumes"]
        .as_vec()
        .unwrap()
        .iter()
        .find(|v| v["name"].as_str() == Some("config"))
        .unwrap();
    let map = of_kind(&docs, "ConfigMap");
    assert_eq!(
        map["metadata"]["name"].as_str(),
        config["configMap"]["name"].as_str()
    );
    let plan = map["data"]["sweep.toml"].as_str().unwrap();
    let parsed: toml::Value = toml::from_str(plan).expect("the plan is TOML");
    assert!(parsed.get("particles").is_some() && parsed.get("hidden").is_some());
}

#[test]
fn per_index_retries_follow_the_job_apis_rules() {
    let docs = manifest("sweep-job.yaml");
    let spec = &of_kind(&docs, "Job")["spec"];
    let completions = spec["completions"].as_i64().unwrap();
    let pod = &spec["template"]["spec"];
    // backoffLimitPerIndex: only for Indexed Jobs, only with restartPolicy Never; so is a
    // podFailurePolicy. (With OnFailure a shard that always exits 2 restarts in place forever.)
    assert!(spec["backoffLimitPerIndex"].as_i64().unwrap() >= 0);
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    // maxFailedIndexes needs backoffLimitPerIndex and is at most completions.
    let max_failed = spec["maxFailedIndexes"].as_i64().unwrap();
    assert!((0..=completions).contains(&max_failed));
    // FailIndex needs backoffLimitPerIndex; an exit-code rule names a container of the pod and
    // the In operator takes non-zero codes. Bad input (exit 2) fails its index at once.
    let container = pod["containers"][0]["name"].as_str().unwrap();
    let rules = spec["podFailurePolicy"]["rules"].as_vec().unwrap();
    let fail_index = rules
        .iter()
        .find(|r| r["action"].as_str() == Some("FailIndex"))
        .expect("a FailIndex rule");
    let codes = &fail_index["onExitCodes"];
    assert_eq!(codes["containerName"].as_str(), Some(container));
    assert_eq!(codes["operator"].as_str(), Some("In"));
    let values: Vec<i64> = codes["values"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert_eq!(values, vec![2], "psonn's exit code for bad input");
}

#[test]
fn each_pod_starts_one_thread_per_cpu_it_requests() {
    let docs = manifest("sweep-job.yaml");
    let container = &of_kind(&docs, "Job")["spec"]["template"]["spec"]["containers"][0];
    assert!(command(container).contains("--threads \"$PSONN_THREADS\""));
    let field = &env(container, "PSONN_THREADS")["valueFrom"]["resourceFieldRef"];
    assert_eq!(field["resource"].as_str(), Some("requests.cpu"));
    assert_eq!(field["containerName"].as_str(), container["name"].as_str());
    assert_eq!(field["divisor"].as_str(), Some("1"), "whole CPUs");
    assert!(container["resources"]["requests"]["cpu"].as_str().is_some());
}

#[test]
fn the_results_claim_is_defined_read_write_many_and_the_merge_job_reads_it() {
    let docs = manifest("sweep-job.yaml");
    let claim = of_kind(&docs, "PersistentVolumeClaim");
    let pod = &of_kind(&docs, "Job")["spec"]["template"]["spec"];
    assert_eq!(
        claim["metadata"]["name"].as_str(),
        Some(results_claim(pod).as_str())
    );
    let modes: Vec<&str> = claim["spec"]["accessModes"]
        .as_vec()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    assert_eq!(
        modes,
        vec!["ReadWriteMany"],
        "pods on several nodes write to it"
    );
    assert!(claim["spec"]["resources"]["requests"]["storage"]
        .as_str()
        .is_some());

    let merge = manifest("merge-job.yaml");
    let job = of_kind(&merge, "Job");
    let merge_pod = &job["spec"]["template"]["spec"];
    assert_eq!(results_claim(merge_pod), results_claim(pod));
    assert_eq!(merge_pod["restartPolicy"].as_str(), Some("Never"));
    let command = command(&merge_pod["containers"][0]);
    assert!(
        command.starts_with("psonn merge")
            && command.contains("--out /results/merged /results/shards/*"),
        "{command}"
    );
    let run =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/k8s/run.sh")).unwrap();
    let merge_name = job["metadata"]["name"].as_str().unwrap();
    assert!(run.contains("sweep-job.yaml") && run.contains("merge-job.yaml"));
    assert!(run.contains(&format!("job/{merge_name}")));
}

#[test]
fn the_configmaps_plan_is_a_valid_sweep() {
    let docs = manifest("sweep-job.yaml");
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
        plan.cells().len() >= completions && plan.cells().len().is_multiple_of(completions),
        "every shard gets the same number of cells: {} cells, {completions} shards",
        plan.cells().len()
    );
}

#[test]
fn the_pods_run_as_the_images_user_and_own_the_claims_files() {
    let image =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Containerfile")).unwrap();
    assert!(
        image.contains("groupadd --gid 10001 psonn")
            && image.contains("useradd --create-home --uid 10001 --gid 10001 psonn")
    );
    for (file, kind) in [("sweep-job.yaml", "Job"), ("merge-job.yaml", "Job")] {
        let docs = manifest(file);
        let context = &of_kind(&docs, kind)["spec"]["template"]["spec"]["securityContext"];
        for (key, id) in [
            ("runAsUser", 10001),
            ("runAsGroup", 10001),
            ("fsGroup", 10001),
        ] {
            assert_eq!(context[key].as_i64(), Some(id), "{file}: {key}");
        }
        assert_eq!(context["runAsNonRoot"].as_bool(), Some(true), "{file}");
    }
}

/// Runs deploy/k8s/run.sh against a stand-in `kubectl` whose sweep Job reaches `end`
/// (Complete or Failed) on its third look: the exit status and every kubectl call made.
fn run_script_against_a_job_that_ends(end: &str) -> (Option<i32>, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("calls");
    let fake = dir.path().join("kubectl");
    std::fs::write(
        &fake,
        format!(
            r#"#!/bin/sh
echo "$*" >> "{log}"
case "$*" in
  *" get job/psonn-sweep "*)
    n=$(grep -c " get job/" "{log}")
    if [ "$n" -ge 5 ]; then
      case "$*" in *'type=="{end}"'*) printf True ;; esac
    fi ;;
esac
"#,
            log = log.display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!(
        "{}:{}",
        dir.path().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let status = std::process::Command::new("bash")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/k8s/run.sh"))
        .arg("--namespace=lab")
        .env("PATH", path)
        .env("PSONN_POLL", "0")
        .output()
        .unwrap()
        .status;
    let calls = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    (status.code(), calls)
}

#[test]
fn run_sh_starts_the_jobs_afresh_waits_for_the_sweep_and_then_merges() {
    let (code, calls) = run_script_against_a_job_that_ends("Complete");
    assert_eq!(code, Some(0), "{calls:#?}");
    assert!(calls[0].starts_with("--namespace=lab delete job/psonn-merge job/psonn-sweep"));
    assert!(calls[1].contains("apply -f") && calls[1].ends_with("sweep-job.yaml"));
    let looks = calls
        .iter()
        .filter(|c| c.contains(" get job/psonn-sweep "))
        .count();
    assert!(looks >= 5, "polled until the condition held: {calls:#?}");
    assert!(
        calls[calls.len() - 2].ends_with("merge-job.yaml"),
        "{calls:#?}"
    );
    assert!(calls[calls.len() - 1].contains("wait --for=condition=Complete"));
}

#[test]
fn run_sh_fails_without_merging_when_the_sweep_fails() {
    let (code, calls) = run_script_against_a_job_that_ends("Failed");
    assert_eq!(code, Some(1), "{calls:#?}");
    assert!(
        !calls.iter().any(|c| c.contains("merge-job.yaml")),
        "{calls:#?}"
    );
}

#[test]
fn the_image_is_built_in_two_stages_and_ships_a_release_binary_without_debug_information() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Containerfile")).unwrap();
    let froms: Vec<&str> = text.lines().filter(|l| l.starts_with("FROM ")).collect();
    assert_eq!(
        froms.len(),
        2,
        "a build stage and a runtime stage: {froms:?}"
    );
    assert!(froms[0].contains(" AS build"), "{froms:?}");
    assert!(
        froms[1].contains("-slim"),
        "a small runtime base: {froms:?}"
    );
    assert!(text.contains("cargo build --release --locked --bin psonn"));
    assert!(text.contains("CARGO_PROFILE_RELEASE_DEBUG=false"));
    assert!(text.contains("CARGO_PROFILE_RELEASE_STRIP=symbols"));
    assert!(text.contains("COPY --from=build /src/target/release/psonn"));
    for manifest_name in ["sweep-job.yaml", "merge-job.yaml"] {
        let docs = manifest(manifest_name);
        let image = of_kind(&docs, "Job")["spec"]["template"]["spec"]["containers"][0]["image"]
            .as_str()
            .unwrap()
            .to_string();
        assert!(
            text.contains(&format!("-t {image}")),
            "{manifest_name} runs the image the Containerfile's build line makes ({image})"
        );
    }
}
