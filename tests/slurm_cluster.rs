//! `deploy/slurm/` on a real Slurm cluster: a one-node cluster (munged, slurmctld, slurmd with a
//! generated `slurm.conf`, everything in a temporary folder, stopped at the end) runs the job
//! array and its dependent merge, and the merged results equal an unsharded sweep's; then one
//! array task is requeued mid-run (`scontrol requeue`) and its second attempt skips the cells
//! it had finished.
//!
//! Needs Slurm and MUNGE (Debian: `slurm-wlm munge`) and root (slurmd starts jobs as their
//! users). Without them the test says it skipped; `PSONN_REQUIRE_SLURM=1` (CI) fails instead.

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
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

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A one-node Slurm cluster in a temporary folder; stopped when dropped.
struct Cluster {
    root: tempfile::TempDir,
    daemons: Vec<Child>,
}

impl Cluster {
    fn start() -> Self {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().to_path_buf();
        let dir = dir.as_path();
        let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout)
            .unwrap()
            .trim()
            .to_string();
        let key = dir.join("munge.key");
        std::fs::write(
            &key,
            (0..1024).map(|i| (i * 131 % 251) as u8).collect::<Vec<_>>(),
        )
        .unwrap();
        set_mode(&key, 0o400);
        let socket = dir.join("munge.socket");
        let mut cluster = Self {
            daemons: Vec::new(),
            root,
        };
        cluster.spawn(
            "munged",
            &[
                "--foreground",
                "--force",
                &format!("--key-file={}", key.display()),
                &format!("--socket={}", socket.display()),
                &format!("--pid-file={}", dir.join("munged.pid").display()),
                &format!("--log-file={}", dir.join("munged.log").display()),
                &format!("--seed-file={}", dir.join("munged.seed").display()),
            ],
        );
        wait_until(Duration::from_secs(10), "munged's socket", || {
            socket.exists()
        });
        for sub in ["state", "spool"] {
            std::fs::create_dir(dir.join(sub)).unwrap();
        }
        let d = |name: &str| dir.join(name).display().to_string();
        // Addresses given, so the cluster needs no name resolution of this host.
        let conf = format!(
            "ClusterName=psonntest\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={}\nSlurmdPort={}\n\
             SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nAuthInfo=socket={}\n\
             CredType=cred/munge\nStateSaveLocation={}\nSlurmdSpoolDir={}\n\
             SlurmctldPidFile={}\nSlurmdPidFile={}\nSlurmctldLogFile={}\nSlurmdLogFile={}\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\nSchedulerType=sched/backfill\nReturnToService=2\n\
             MpiDefault=none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
             PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            free_port(),
            free_port(),
            socket.display(),
            d("state"),
            d("spool"),
            d("slurmctld.pid"),
            d("slurmd.pid"),
            d("slurmctld.log"),
            d("slurmd.log"),
        );
        std::fs::write(dir.join("slurm.conf"), conf).unwrap();
        let conf = d("slurm.conf");
        cluster.spawn("slurmctld", &["-D", "-f", &conf]);
        cluster.spawn("slurmd", &["-D", "-f", &conf]);
        wait_until(Duration::from_secs(60), "the node to be idle", || {
            cluster.output("sinfo", &["-h", "-o", "%t"]).trim() == "idle"
        });
        cluster
    }

    fn dir(&self) -> &Path {
        self.root.path()
    }

    fn spawn(&mut self, daemon: &str, args: &[&str]) {
        let log = std::fs::File::create(self.dir().join(format!("{daemon}.out"))).unwrap();
        let child = Command::new(which(daemon).unwrap())
            .args(args)
            .process_group(0)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{daemon}: {e}"));
        self.daemons.push(child);
    }

    /// A Slurm client command against this cluster.
    fn client(&self, tool: &str) -> Command {
        let mut cmd = Command::new(which(tool).unwrap_or_else(|| tool.into()));
        cmd.env("SLURM_CONF", self.dir().join("slurm.conf"));
        cmd
    }

    fn output(&self, tool: &str, args: &[&str]) -> String {
        let o = self.client(tool).args(args).output().unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    }

    /// Runs `deploy/slurm/submit.sh` in `work`: the array job's and the merge job's ids.
    fn submit(&self, work: &Path, config: &str, results: &str, args: &[&str]) -> (String, String) {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm/submit.sh");
        let o = self
            .client("bash")
            .arg(script)
            .args(args)
            .current_dir(work)
            .env("PSONN", env!("CARGO_BIN_EXE_psonn"))
            .env("PSONN_CONFIG", config)
            .env("PSONN_RESULTS", results)
            .env("PSONN_BACKEND", "cpu")
            .output()
            .unwrap();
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
    fn wait_done(&self, jobs: &[&str], timeout: Duration) {
        let list = jobs.join(",");
        wait_until(timeout, "the jobs to end", || {
            self.output("squeue", &["-h", "-j", &list, "-o", "%i %T"])
                .trim()
                .is_empty()
        });
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (their step daemons end with them), then the daemons, each with the
        // processes it started (its process group), last started first; the folder goes with
        // `root`.
        let _ = self.client("scancel").args(["--partition=test"]).status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10)
            && !self.output("squeue", &["-h"]).trim().is_empty()
        {
            std::thread::sleep(Duration::from_millis(200));
        }
        for child in self.daemons.iter_mut().rev() {
            let pid = child.id() as i32;
            // A daemon's helpers (slurmctld's slurmscriptd) may leave its process group.
            for helper in children_of(pid) {
                // SAFETY: kill(2) on a process id; it touches no memory.
                unsafe {
                    libc::kill(helper, libc::SIGKILL);
                }
            }
            // SAFETY: as above, the negative pid names the group the daemon leads (spawned
            // with its own).
            unsafe {
                libc::kill(-pid, libc::SIGKILL);
            }
            let _ = child.wait();
            let start = Instant::now();
            // SAFETY: signal 0 only asks whether the group still has a process.
            while unsafe { libc::kill(-pid, 0) } == 0 && start.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: i32) -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|stat| {
                // pid (comm) state ppid …; comm may hold spaces, so split after the last ')'.
                stat.rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<i32>().ok())
                    == Some(pid)
            })
        })
        .collect()
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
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
    let one_cpu = "--cpus-per-task=1";

    // 8 cells over 4 shards, then the merge once all have succeeded.
    std::fs::write(work.join("small.toml"), format!("{GRID}iterations = 300\n")).unwrap();
    let started = Instant::now();
    let (array, merge) = cluster.submit(&work, "small.toml", "small", &["4", one_cpu]);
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

    // Cells of about a second over 2 shards; shard 0 is requeued after its first cell.
    std::fs::write(
        work.join("long.toml"),
        format!("{GRID}iterations = 100000\n"),
    )
    .unwrap();
    let started = Instant::now();
    let (array, merge) = cluster.submit(&work, "long.toml", "long", &["2", one_cpu]);
    let cells = work.join("long/shards/0/cells");
    wait_until(Duration::from_secs(120), "shard 0's first cell", || {
        std::fs::read_dir(&cells).is_ok_and(|d| d.count() > 0)
    });
    let task = format!("{array}_0");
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
    assert!(
        log.contains("psonn shard 0/2, attempt 1") && log.contains("psonn shard 0/2, attempt 2"),
        "{log}"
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
