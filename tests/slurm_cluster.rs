//! `deploy/slurm/` on a real Slurm cluster: a one-node cluster brought up by
//! `deploy/slurm/local-cluster.sh` (munged, slurmctld, slurmd with a generated `slurm.conf`,
//! everything in a temporary folder, stopped at the end) runs the job array and its dependent
//! merge with a site's partition and account, and the merged results equal an unsharded sweep's;
//! a request for more CPUs than any node has is refused; one shard re-runs by hand; then one
//! array task is requeued mid-run (`scontrol requeue`) and its second attempt skips the cells
//! it had finished.
//!
//! Needs Slurm and MUNGE (Debian: `slurm-wlm munge`) and root (slurmd starts jobs as their
//! users). Without them the test says it skipped; `PSONN_REQUIRE_SLURM=1` (CI) fails instead.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;

/// Why this machine cannot run the cluster, if it cannot.
fn missing_prerequisite() -> Option<String> {
    for tool in [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "squeue",
        "scontrol",
        "sinfo",
    ] {
        if which(tool).is_none() {
            return Some(format!("no {tool} (apt-get install slurm-wlm munge)"));
        }
    }
    // SAFETY: geteuid has no preconditions and only reads the process's credentials.
    if unsafe { libc::geteuid() } != 0 {
        return Some("slurmd needs root".into());
    }
    None
}

fn which(tool: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin".into(), "/sbin".into()])
        .map(|d| d.join(tool))
        .find(|p| p.is_file())
}

/// A one-node Slurm cluster in a temporary folder, brought up and down by
/// `deploy/slurm/local-cluster.sh` (the recipe docs/sweeps.md gives users); stopped when dropped.
struct Cluster {
    root: tempfile::TempDir,
}

/// `deploy/slurm/local-cluster.sh ACTION DIR`.
fn recipe(action: &str, dir: &Path) -> std::process::Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/local-cluster.sh");
    Command::new("bash")
        .arg(script)
        .arg(action)
        .arg(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

impl Cluster {
    fn start() -> Self {
        let root = tempfile::tempdir().unwrap();
        let o = recipe("start", &root.path().join("cluster"));
        assert!(
            o.status.success(),
            "local-cluster.sh start: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let cluster = Self { root };
        let status = recipe("status", &cluster.dir().join("cluster"));
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stdout)
        );
        cluster
    }

    fn dir(&self) -> &Path {
        self.root.path()
    }

    /// A Slurm client command against this cluster.
    fn client(&self, tool: &str) -> Command {
        let mut cmd = Command::new(which(tool).unwrap_or_else(|| tool.into()));
        cmd.env("SLURM_CONF", self.dir().join("cluster/slurm.conf"));
        cmd
    }

    fn output(&self, tool: &str, args: &[&str]) -> String {
        let o = self.client(tool).args(args).output().unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    }

    /// A command in `work` with the sweep's environment.
    fn in_work(&self, tool: &str, work: &Path, config: &str, results: &str) -> Command {
        let mut cmd = self.client(tool);
        cmd.current_dir(work)
            .env("PSONN", env!("CARGO_BIN_EXE_psonn"))
            .env("PSONN_CONFIG", config)
            .env("PSONN_RESULTS", results)
            .env("PSONN_BACKEND", "cpu");
        cmd
    }

    /// Runs `deploy/slurm/submit.sh` in `work`.
    fn try_submit(
        &self,
        work: &Path,
        config: &str,
        results: &str,
        args: &[&str],
    ) -> std::process::Output {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/submit.sh");
        self.in_work("bash", work, config, results)
            .arg(script)
            .args(args)
            .output()
            .unwrap()
    }

    /// Runs `deploy/slurm/submit.sh` in `work`: the array job's and the merge job's ids.
    fn submit(&self, work: &Path, config: &str, results: &str, args: &[&str]) -> (String, String) {
        let o = self.try_submit(work, config, results, args);
        let stdout = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(
            o.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        // "sweep array job N (S shards), merge job M"
        let words: Vec<&str> = stdout.split_whitespace().collect();
        (words[3].to_string(), words[words.len() - 1].to_string())
    }

    /// Waits until none of `jobs` is in the queue.
    /// Waits until none of `jobs` is in the queue. An `squeue` that fails (slurmctld busy on a
    /// loaded machine) says nothing; only an answered, empty listing ends the wait.
    fn wait_done(&self, jobs: &[&str], timeout: Duration) {
        let list = jobs.join(",");
        wait_until(timeout, "the jobs to end", || {
            let o = self
                .client("squeue")
                .args(["-h", "-j", &list, "-o", "%i %T"])
                .output()
                .unwrap();
            o.status.success() && String::from_utf8_lossy(&o.stdout).trim().is_empty()
        });
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let o = recipe("stop", &self.dir().join("cluster"));
        if !o.status.success() {
            eprintln!(
                "local-cluster.sh stop: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
}

fn wait_until(timeout: Duration, what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// `results.json` without what differs between runs by nature: every number but wall times and
/// speeds stays.
fn numbers(dir: &Path) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(map) => {
                // Wall times and speeds, and the backend's description (its thread count).
                map.retain(|k, _| {
                    !matches!(
                        k.as_str(),
                        "wall_time_s" | "forward_passes_per_s" | "adapter" | "backend"
                    )
                });
                map.values_mut().for_each(strip);
            }
            Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(dir.join("results.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut v: Value = serde_json::from_str(&text).unwrap();
    strip(&mut v);
    v
}

/// An unsharded sweep of `config` in `work/out`.
fn reference(work: &Path, config: &str, out: &str) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_psonn"))
        .args([
            "sweep",
            "--backend",
            "cpu",
            "--quiet",
            "--config",
            config,
            "--out",
            out,
        ])
        .current_dir(work)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    numbers(&work.join(out))
}

const GRID: &str = "particles = [10, 20]\nhidden = [3, 4]\nseeds = 2\ndatasets = [\"arbitrary\"]\n";

#[test]
fn the_slurm_array_and_its_merge_equal_an_unsharded_sweep_and_a_requeued_task_resumes() {
    if let Some(why) = missing_prerequisite() {
        assert!(
            std::env::var("PSONN_REQUIRE_SLURM").as_deref() != Ok("1"),
            "PSONN_REQUIRE_SLURM=1 but {why}"
        );
        common::skips::not_here(&format!("no Slurm cluster here ({why})"));
        return;
    }
    let cluster = Cluster::start();
    let work = cluster.dir().join("work");
    std::fs::create_dir(&work).unwrap();
    // The recipe's partition is not a default and the site wants an account: every option must
    // reach both jobs.
    let site = ["--partition=local", "--account=psonn", "--cpus-per-task=1"];

    // A request larger than every node is refused before anything is queued.
    std::fs::write(work.join("small.toml"), format!("{GRID}iterations = 300\n")).unwrap();
    let o = cluster.try_submit(
        &work,
        "small.toml",
        "small",
        &["4", "--partition=local", "--cpus-per-task=4096"],
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no node in partition 'local' has more than")
    );
    assert!(
        cluster.output("squeue", &["-h"]).trim().is_empty(),
        "nothing queued"
    );

    // 8 cells over 4 shards, then the merge once all have succeeded.
    let started = Instant::now();
    let (array, merge) =
        cluster.submit(&work, "small.toml", "small", &[&["4"][..], &site].concat());
    for job in [&array, &merge] {
        let shown = cluster.output("scontrol", &["show", "job", job]);
        assert!(
            shown.contains("Account=psonn") && shown.contains("Partition=local"),
            "job {job} lacks the site's options: {shown}"
        );
    }
    cluster.wait_done(&[&array, &merge], Duration::from_secs(240));
    let took = started.elapsed();
    assert_eq!(
        numbers(&work.join("small/merged")),
        reference(&work, "small.toml", "small-ref"),
        "the merged shards equal the unsharded sweep"
    );
    for shard in 0..4 {
        assert!(work
            .join(format!("small/shards/{shard}/sweep.json"))
            .exists());
    }
    eprintln!("slurm: 4 shards of 8 cells and the merge in {took:.1?}");

    // One shard again, by hand, with the shard count given explicitly.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/sweep.sbatch");
    let o = cluster
        .in_work("sbatch", &work, "small.toml", "small")
        .env("PSONN_SHARDS", "4")
        .args([
            "--parsable",
            "--array=3",
            "--partition=local",
            "--cpus-per-task=1",
        ])
        .arg(&script)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = String::from_utf8_lossy(&o.stdout).trim().to_string();
    cluster.wait_done(&[&again], Duration::from_secs(120));
    let log = std::fs::read_to_string(work.join(format!("psonn-sweep-{again}_3.log"))).unwrap();
    assert!(
        log.contains("psonn shard 3/4") && log.contains("already finished"),
        "{log}"
    );

    // Cells of about a second over 2 shards; shard 0 is requeued after its first cell.
    std::fs::write(
        work.join("long.toml"),
        format!("{GRID}iterations = 100000\n"),
    )
    .unwrap();
    let started = Instant::now();
    let (array, merge) = cluster.submit(&work, "long.toml", "long", &[&["2"][..], &site].concat());
    let cells = work.join("long/shards/0/cells");
    wait_until(Duration::from_secs(120), "shard 0's first cell", || {
        std::fs::read_dir(&cells).is_ok_and(|d| d.count() > 0)
    });
    let task = format!("{array}_0");
    let requeued = Instant::now();
    let requeue = cluster
        .client("scontrol")
        .args(["requeue", &task])
        .status()
        .unwrap();
    assert!(requeue.success(), "scontrol requeue {task}");
    // Slurm holds a requeued job for a while before it is eligible again; release it now.
    wait_until(
        Duration::from_secs(30),
        "the requeued task to be pending",
        || {
            cluster
                .output("squeue", &["-h", "-j", &task, "-o", "%T"])
                .trim()
                == "PENDING"
        },
    );
    // Released before the node has cleaned up after the first attempt, the task would start
    // and be killed at once ("Job credential revoked"): wait until nothing is completing.
    wait_until(
        Duration::from_secs(60),
        "the node to finish the first attempt",
        || {
            let node = cluster
                .client("scontrol")
                .args(["show", "node"])
                .output()
                .unwrap();
            let completing = cluster
                .client("squeue")
                .args(["-h", "-t", "CG"])
                .output()
                .unwrap();
            node.status.success()
                && completing.status.success()
                && !String::from_utf8_lossy(&node.stdout).contains("COMPLETING")
                && String::from_utf8_lossy(&completing.stdout)
                    .trim()
                    .is_empty()
        },
    );
    // slurmd revokes the first attempt's credential at whole-second resolution and refuses a
    // launch credential made in the same second ("Job credential revoked" again): release the
    // task at least two seconds after the requeue.
    std::thread::sleep(Duration::from_secs(2).saturating_sub(requeued.elapsed()));
    let release = cluster
        .client("scontrol")
        .args(["update", &format!("jobid={task}"), "StartTime=now"])
        .status()
        .unwrap();
    assert!(release.success());
    cluster.wait_done(&[&array, &merge], Duration::from_secs(300));
    eprintln!(
        "slurm: 2 shards of 4 cells of 100,000 iterations, one requeued, and the merge in {:.1?}",
        started.elapsed()
    );
    for shard in 0..2 {
        let dir = work.join(format!("long/shards/{shard}/cells"));
        let seconds: f64 = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| {
                let text = std::fs::read_to_string(e.unwrap().path()).unwrap();
                let cell: Value = serde_json::from_str(&text).unwrap();
                cell["wall_time_s"].as_f64().unwrap()
            })
            .sum();
        eprintln!("slurm: shard {shard}/2 cells' wall time {seconds:.2} s");
    }
    let log = std::fs::read_to_string(work.join(format!("psonn-sweep-{array}_0.log"))).unwrap();
    let ctld =
        std::fs::read_to_string(cluster.dir().join("cluster/slurmctld.log")).unwrap_or_default();
    let ctld_tail: Vec<&str> = ctld.lines().rev().take(40).collect();
    assert!(
        log.contains("psonn shard 0/2, attempt 1") && log.contains("psonn shard 0/2, attempt 2"),
        "{log}\nslurmctld, newest first:\n{}",
        ctld_tail.join("\n")
    );
    assert!(
        log.contains("cells already finished"),
        "the second attempt skipped: {log}"
    );
    assert_eq!(
        numbers(&work.join("long/merged")),
        reference(&work, "long.toml", "long-ref"),
        "the merge after a requeue equals the unsharded sweep"
    );
}
