//! The sweep's cluster files run for real, each merged and compared with one
//! unsharded run of the same sample:
//!
//! - `cluster/sweep.sbatch`, unchanged, as a job array of four shards on a
//!   single-node Slurm cluster the test starts in a temporary directory of
//!   its own (its own `slurm.conf`, state, spool and log directories, munge
//!   key and socket; the node is this host, reached over loopback). Then one
//!   shard's rows are taken away and another's left under its temporary
//!   name: the merge must name both and print the command that reruns them,
//!   and that command, run as printed, must complete the sweep. The test
//!   stops the daemons it started (munged, slurmctld, slurmd) by their
//!   process ids, also when it fails.
//! - `cluster/sweep-job.yaml`'s container command, once for each
//!   `JOB_COMPLETION_INDEX` of its `completions`, and
//!   `cluster/sweep-merge-job.yaml`'s merge.
//!
//! Solve times are the only figures that differ between two runs of the same
//! closed loop; every other value of the aggregate and of the rows must be
//! equal. The sweep binary is built by cargo for the test (an example, so
//! cargo gives no path to it; the test asks cargo to build it and takes the
//! path cargo reports).
//!
//! Without Slurm and munge (Debian's `slurm-wlm` and `munge`) or without
//! root (slurmd runs the jobs as their users) the Slurm test is skipped with
//! a notice; under `CI=true` it fails instead (`.ci/run` installs the
//! packages).

use std::collections::BTreeMap;
use std::fs;
use std::io::Write as _;
use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use robot_arm::sweep::{RunRow, read_rows};

const REPO: &str = env!("CARGO_MANIFEST_DIR");

/// The sample both tests shard: a shipped family, small enough for a test.
const FAMILY: &str = "scenarios/families/mixed.toml";
const SAMPLES: usize = 12;
/// The sweep's default schedulers: fixed, fuzzy, fuzzy-tuned.
const SCHEDULERS: usize = 3;

/// How long the daemons may take to come up.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a job array may take from submission to its last task's end.
const JOB_TIMEOUT: Duration = Duration::from_secs(90);

/// The sweep example, built by cargo with the test's own profile and
/// target directory. `--workspace` resolves features as
/// `cargo test --workspace` does, so that after it the build is a no-op
/// (the example alone would build its dependencies with other features).
fn sweep_binary() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        // The test runs as TARGET/PROFILE/deps/suite-HASH.
        let exe = std::env::current_exe().expect("the test's path");
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("the test binary in TARGET/PROFILE/deps");
        let target_dir = profile_dir.parent().expect("a target directory");
        let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") => "dev".to_string(),
            Some(name) => name.to_string(),
            None => panic!("no profile directory above {}", exe.display()),
        };
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let out = Command::new(cargo)
            .args([
                "build",
                "--workspace",
                "--example",
                "sweep",
                "--profile",
                &profile,
            ])
            .arg("--target-dir")
            .arg(target_dir)
            .arg("--message-format=json-render-diagnostics")
            .current_dir(REPO)
            .stderr(Stdio::inherit())
            .output()
            .expect("cargo runs");
        assert!(out.status.success(), "cargo build --example sweep failed");
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|m| {
                m["reason"] == "compiler-artifact"
                    && m["target"]["name"] == "sweep"
                    && m["target"]["kind"] == serde_json::json!(["example"])
            })
            .find_map(|m| m["executable"].as_str().map(PathBuf::from))
            .expect("cargo names the sweep example's executable")
    })
}

/// A fresh directory for one test's files, under the system's temporary
/// directory (short paths: munge's socket path must fit a socket address).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nmpc-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    fs::set_permissions(&dir, fs::Permissions::from_mode(0o755)).unwrap();
    dir
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The aggregate (its JSON without the solve times) and the rows (sorted,
/// solve times zeroed) a sweep wrote into `dir`.
fn untimed_sweep(dir: &Path) -> (serde_json::Value, Vec<RunRow>) {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.remove("solve_median_us");
                m.remove("solve_max_us");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let file = dir.join("aggregate.json");
    let text = fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let mut aggregate: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut aggregate);
    let mut rows = read_rows(&dir.join("runs.csv")).unwrap();
    for r in &mut rows {
        r.solve_median_us = 0.0;
        r.solve_max_us = 0.0;
    }
    rows.sort_by(|a, b| (a.sample, &a.scheduler).cmp(&(b.sample, &b.scheduler)));
    (aggregate, rows)
}

/// The sample run whole, in one process.
fn unsharded() -> &'static (serde_json::Value, Vec<RunRow>) {
    static WHOLE: OnceLock<(serde_json::Value, Vec<RunRow>)> = OnceLock::new();
    WHOLE.get_or_init(|| {
        let dir = scratch("sweep-whole");
        run(Command::new(sweep_binary())
            .arg(FAMILY)
            .args(["--samples", &SAMPLES.to_string(), "--quiet", "--out"])
            .arg(&dir)
            .current_dir(REPO));
        let whole = untimed_sweep(&dir);
        assert_eq!(whole.0["samples"], SAMPLES, "{}", whole.0);
        assert_eq!(whole.0["runs"], SAMPLES * SCHEDULERS, "{}", whole.0);
        assert_eq!(whole.1.len(), SAMPLES * SCHEDULERS);
        assert!(
            whole.1.iter().all(RunRow::ok),
            "a loop failed: {:?}",
            whole.1
        );
        let _ = fs::remove_dir_all(&dir);
        whole
    })
}

/// Asserts that the sweep merged into `dir` is the unsharded sweep.
fn assert_unsharded(dir: &Path, what: &str) {
    let (aggregate, rows) = untimed_sweep(dir);
    let (whole_aggregate, whole_rows) = unsharded();
    assert_eq!(&rows, whole_rows, "{what}: the merged rows");
    assert_eq!(&aggregate, whole_aggregate, "{what}: the merged aggregate");
}

/// The lines of a failed merge's message that rerun shards: those between
/// `rerun with:` and `then merge again`.
fn rerun_commands(message: &str) -> Vec<String> {
    message
        .lines()
        .skip_while(|l| l.trim() != "rerun with:")
        .skip(1)
        .take_while(|l| l.trim() != "then merge again")
        .map(|l| l.trim().to_string())
        .collect()
}

// --- Slurm ---------------------------------------------------------------

/// A program of the Slurm and munge packages (daemons are in sbin, which a
/// test's PATH may lack).
fn program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin".into(), "/sbin".into()])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The daemons' and clients' programs, or `None` (after a notice) when the
/// test is to be skipped.
fn slurm_programs() -> Option<BTreeMap<&'static str, PathBuf>> {
    let names = [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "sinfo",
        "squeue",
        "scancel",
        "scontrol",
    ];
    let found: BTreeMap<_, _> = names
        .iter()
        .filter_map(|&n| program(n).map(|p| (n, p)))
        .collect();
    let missing: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| !found.contains_key(n))
        .collect();
    let root = fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .map(|ids| ids.split_whitespace().next() == Some("0"))
        })
        .unwrap_or(false);
    let problem = if !missing.is_empty() {
        format!(
            "{} not found (apt-get install slurm-wlm munge; .ci/run installs them)",
            missing.join(", ")
        )
    } else if !root {
        "it needs root (slurmd starts the jobs as their users): run the tests as root".to_string()
    } else {
        return Some(found);
    };
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "Slurm test under CI=true: {problem}"
    );
    // Written to stderr itself, not through `eprintln!`, so that the test
    // harness does not capture the notice of a passing test.
    let _ = writeln!(std::io::stderr(), "Slurm test skipped: {problem}");
    None
}

/// Two TCP ports free on this host now (both held while the second is
/// chosen, so they differ).
fn free_ports() -> (u16, u16) {
    let a = TcpListener::bind("127.0.0.1:0").unwrap();
    let b = TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// A single-node Slurm cluster in a directory of its own; dropping it
/// cancels its jobs and stops its daemons by process id.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    host: String,
    programs: BTreeMap<&'static str, PathBuf>,
    /// The daemons, in the order they started.
    daemons: Vec<(&'static str, Child)>,
    /// Jobs submitted, to cancel when the test ends before they do.
    jobs: Vec<String>,
}

impl Cluster {
    fn start(dir: &Path, programs: BTreeMap<&'static str, PathBuf>) -> Cluster {
        for d in ["munge", "state", "spool", "log"] {
            fs::create_dir_all(dir.join(d)).unwrap();
        }
        // munged wants its key private and its socket's directory open to
        // all who authenticate through it.
        fs::set_permissions(dir.join("munge"), fs::Permissions::from_mode(0o755)).unwrap();
        let key_dir = dir.join("munge-key");
        fs::create_dir_all(&key_dir).unwrap();
        fs::set_permissions(&key_dir, fs::Permissions::from_mode(0o700)).unwrap();
        let key = key_dir.join("munge.key");
        let mut bytes = vec![0u8; 1024];
        std::io::Read::read_exact(&mut fs::File::open("/dev/urandom").unwrap(), &mut bytes)
            .unwrap();
        fs::write(&key, bytes).unwrap();
        fs::set_permissions(&key, fs::Permissions::from_mode(0o600)).unwrap();

        let host = fs::read_to_string("/proc/sys/kernel/hostname")
            .expect("the host's name")
            .trim()
            .split('.')
            .next()
            .unwrap()
            .to_string();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let (ctld_port, slurmd_port) = free_ports();
        let socket = dir.join("munge/munge.sock");
        let p = |rel: &str| dir.join(rel).display().to_string();
        let conf = dir.join("slurm.conf");
        fs::write(
            &conf,
            format!(
                "# A single-node cluster of the sweep's test: this host, loopback only.\n\
                 ClusterName=sweeptest\n\
                 SlurmctldHost={host}(127.0.0.1)\n\
                 SlurmctldPort={ctld_port}\n\
                 SlurmdPort={slurmd_port}\n\
                 AuthType=auth/munge\n\
                 CredType=cred/munge\n\
                 AuthInfo=socket={socket}\n\
                 SlurmUser=root\n\
                 SlurmdUser=root\n\
                 StateSaveLocation={state}\n\
                 SlurmdSpoolDir={spool}\n\
                 SlurmctldPidFile={ctld_pid}\n\
                 SlurmdPidFile={slurmd_pid}\n\
                 SlurmctldLogFile={ctld_log}\n\
                 SlurmdLogFile={slurmd_log}\n\
                 ProctrackType=proctrack/linuxproc\n\
                 TaskPlugin=task/none\n\
                 SelectType=select/cons_tres\n\
                 SelectTypeParameters=CR_Core\n\
                 SchedulerType=sched/backfill\n\
                 MpiDefault=none\n\
                 MailProg=/bin/true\n\
                 ReturnToService=2\n\
                 JobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\n\
                 JobCompType=jobcomp/none\n\
                 SlurmdParameters=config_overrides\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
                 PartitionName=sweep Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                socket = socket.display(),
                state = p("state"),
                spool = p("spool"),
                ctld_pid = p("slurmctld.pid"),
                slurmd_pid = p("slurmd.pid"),
                ctld_log = p("log/slurmctld.log"),
                slurmd_log = p("log/slurmd.log"),
            ),
        )
        .unwrap();
        let mut cluster = Cluster {
            dir: dir.to_path_buf(),
            conf,
            host,
            programs,
            daemons: Vec::new(),
            jobs: Vec::new(),
        };

        let munged = cluster
            .program("munged")
            .arg("--foreground")
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--pid-file={}", p("munge/munged.pid")))
            .arg(format!("--seed-file={}", p("munge/munged.seed")))
            .arg(format!("--log-file={}", p("log/munged.log")))
            .stdout(log_file(dir, "munged.out"))
            .stderr(log_file(dir, "munged.out"))
            .spawn()
            .expect("munged starts");
        cluster.daemons.push(("munged", munged));
        cluster.wait_for("munged's socket", |_| socket.exists());

        let conf = cluster.conf.clone();
        let ctld = cluster
            .program("slurmctld")
            .args(["-D", "-i", "-f"])
            .arg(&conf)
            .stdout(log_file(dir, "slurmctld.out"))
            .stderr(log_file(dir, "slurmctld.out"))
            .spawn()
            .expect("slurmctld starts");
        cluster.daemons.push(("slurmctld", ctld));
        let host = cluster.host.clone();
        let slurmd = cluster
            .program("slurmd")
            .args(["-D", "-N", &host, "-f"])
            .arg(&conf)
            .stdout(log_file(dir, "slurmd.out"))
            .stderr(log_file(dir, "slurmd.out"))
            .spawn()
            .expect("slurmd starts");
        cluster.daemons.push(("slurmd", slurmd));
        cluster.wait_for("the node to be idle", |c| {
            c.program("sinfo")
                .args(["-h", "-N", "-o", "%T", "-n", &c.host])
                .output()
                .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    /// A command of the cluster's (its configuration in `SLURM_CONF`).
    fn program(&self, name: &str) -> Command {
        let mut c = Command::new(&self.programs[name]);
        c.env("SLURM_CONF", &self.conf).stdin(Stdio::null());
        c
    }

    /// Waits until `ready` holds, or panics (with the logs) when a daemon
    /// exits or [`START_TIMEOUT`] passes.
    fn wait_for(&mut self, what: &str, ready: impl Fn(&Cluster) -> bool) {
        let started = Instant::now();
        while !ready(self) {
            let exited = self
                .daemons
                .iter_mut()
                .find_map(|(name, child)| child.try_wait().ok().flatten().map(|s| (*name, s)));
            if let Some((name, status)) = exited {
                panic!("{name} exited ({status})\n{}", self.logs());
            }
            if started.elapsed() > START_TIMEOUT {
                panic!("no {what} after {START_TIMEOUT:?}\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Submits a job with `sbatch` as run by `cmd` (its output in a file),
    /// records its id and waits until it leaves the queue; panics after
    /// [`JOB_TIMEOUT`].
    fn run_job(&mut self, what: &str, mut cmd: Command) {
        let out = self.dir.join(format!("log/{what}.out"));
        let mut child = cmd
            .stdout(log_file(&self.dir, &format!("{what}.out")))
            .stderr(log_file(&self.dir, &format!("{what}.out")))
            .spawn()
            .unwrap_or_else(|e| panic!("{what}: cannot run {cmd:?}: {e}"));
        let started = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > JOB_TIMEOUT {
                let _ = child.kill();
                let _ = child.wait();
                self.record_job(&out);
                panic!("{what}: not done after {JOB_TIMEOUT:?}\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(200));
        };
        let job = self.record_job(&out);
        assert!(
            status.success(),
            "{what}: {cmd:?} failed ({status})\n{}",
            self.logs()
        );
        let job = job.unwrap_or_else(|| panic!("{what}: no job id\n{}", self.logs()));
        // `sbatch --wait` returns when the job has ended; a plain `sbatch`
        // right after submitting it.
        while self
            .program("squeue")
            .args(["-h", "-j", &job, "-o", "%i"])
            .output()
            .is_ok_and(|o| !o.stdout.is_empty())
        {
            if started.elapsed() > JOB_TIMEOUT {
                panic!(
                    "{what}: job {job} not done after {JOB_TIMEOUT:?}\n{}",
                    self.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// The job id in `sbatch`'s output file, recorded for cleaning up.
    fn record_job(&mut self, out: &Path) -> Option<String> {
        let text = fs::read_to_string(out).ok()?;
        let job = text
            .lines()
            .find_map(|l| l.strip_prefix("Submitted batch job "))?
            .trim()
            .to_string();
        self.jobs.push(job.clone());
        Some(job)
    }

    /// The ends of the cluster's log files, for a failure's message.
    fn logs(&self) -> String {
        let mut text = String::new();
        let mut files: Vec<PathBuf> = fs::read_dir(self.dir.join("log"))
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        files.sort();
        for f in files {
            let body = fs::read_to_string(&f).unwrap_or_default();
            let lines: Vec<&str> = body.lines().collect();
            let tail = &lines[lines.len().saturating_sub(15)..];
            text.push_str(&format!("--- {}\n{}\n", f.display(), tail.join("\n")));
        }
        text
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.jobs.is_empty() {
            let _ = self.program("scancel").args(&self.jobs).status();
            let deadline = Instant::now() + Duration::from_secs(15);
            while Instant::now() < deadline
                && self
                    .program("squeue")
                    .args(["-h", "-o", "%i"])
                    .output()
                    .is_ok_and(|o| !o.stdout.is_empty())
            {
                std::thread::sleep(Duration::from_millis(300));
            }
        }
        // The node first, the controller, then munge: each by its id.
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(50));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

fn log_file(dir: &Path, name: &str) -> fs::File {
    fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("log").join(name))
        .unwrap()
}

#[test]
fn slurm_job_array_merges_into_the_unsharded_sweep() {
    let Some(programs) = slurm_programs() else {
        return;
    };
    let bin = sweep_binary();
    let whole = unsharded();
    let dir = scratch("slurm");
    let mut cluster = Cluster::start(&dir, programs);
    let work = dir.join("work");
    let shards = dir.join("shards");
    fs::create_dir_all(&work).unwrap();

    // The script as users submit it, from a directory of their own; the
    // node has fewer CPUs than the script's 8 per task.
    let mut sbatch = cluster.program("sbatch");
    sbatch
        .args(["--wait", "--array=0-3", "--cpus-per-task=1"])
        .arg(format!("--output={}/log/sweep-%A_%a.log", dir.display()))
        .arg(Path::new(REPO).join("cluster/sweep.sbatch"))
        .arg("--family")
        .arg(Path::new(REPO).join(FAMILY))
        .args(["--samples", &SAMPLES.to_string(), "--out"])
        .arg(&shards)
        .arg("--bin")
        .arg(bin)
        .current_dir(&work);
    cluster.run_job("array", sbatch);
    for k in 0..4 {
        assert!(
            shards.join(format!("runs-{k}-of-4.csv")).is_file(),
            "shard {k}/4 wrote no rows\n{}",
            cluster.logs()
        );
    }
    let merged = dir.join("merged");
    let merge = || {
        Command::new(bin)
            .arg("--merge")
            .arg(&shards)
            .arg("--out")
            .arg(&merged)
            .arg("--quiet")
            .current_dir(&work)
            .output()
            .unwrap()
    };
    let out = merge();
    assert!(
        out.status.success(),
        "merge: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_unsharded(&merged, "4 shards under Slurm");
    assert_eq!(whole.1.len(), SAMPLES * SCHEDULERS);

    // Shard 1 stopped while writing (its rows still under the temporary
    // name), shard 3 never ran.
    fs::rename(
        shards.join("runs-1-of-4.csv"),
        shards.join("runs-1-of-4.csv.part"),
    )
    .unwrap();
    fs::remove_file(shards.join("runs-3-of-4.csv")).unwrap();
    let out = merge();
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the merge took 2 of 4 shards");
    assert!(
        message.contains("shard 1/4: incomplete") && message.contains("shard 3/4: missing"),
        "{message}"
    );
    let commands = rerun_commands(&message);
    assert_eq!(commands.len(), 1, "one sbatch for both shards: {message}");
    assert!(
        commands[0].contains("sbatch --array=1,3 "),
        "not an array of shards 1 and 3: {message}"
    );
    let mut rerun = Command::new("sh");
    rerun
        .arg("-c")
        .arg(&commands[0])
        .env("SLURM_CONF", &cluster.conf)
        .current_dir(&dir);
    cluster.run_job("rerun", rerun);
    let out = merge();
    assert!(
        out.status.success(),
        "merge after the rerun: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        cluster.logs()
    );
    assert_unsharded(&merged, "4 shards, 2 of them rerun");
    drop(cluster);
    let _ = fs::remove_dir_all(&dir);
}

// --- Kubernetes ------------------------------------------------------------

/// What the test takes from a Job's manifest: `completions`, the
/// container's environment and its `sh -c` command.
struct PodSpec {
    completions: Option<usize>,
    env: Vec<(String, String)>,
    command: String,
}

fn indent(line: &str) -> usize {
    line.len() - line.trim_start().len()
}

/// Reads the few fields of a Job manifest the test needs; it knows only
/// the layout of the files in `cluster/` (a block list of `name`/`value`
/// pairs under `env:`, and `command:` as `sh`, `-c` and a folded `>-`
/// block) and panics on any other.
fn pod_spec(file: &str) -> PodSpec {
    let path = Path::new(REPO).join(file);
    let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
    let lines: Vec<&str> = text.lines().collect();
    let unquote = |s: &str| s.trim().trim_matches('"').to_string();
    let completions = lines
        .iter()
        .find_map(|l| l.trim().strip_prefix("completions:"))
        .map(|n| {
            n.trim()
                .parse()
                .unwrap_or_else(|e| panic!("{file}: completions: {e}"))
        });
    let at = |key: &str| {
        lines
            .iter()
            .position(|l| l.trim() == key)
            .unwrap_or_else(|| panic!("{file}: no `{key}`"))
    };
    let env_at = at("env:");
    let mut env = Vec::new();
    let mut i = env_at + 1;
    while i + 1 < lines.len() && indent(lines[i]) > indent(lines[env_at]) {
        let name = lines[i]
            .trim()
            .strip_prefix("- name:")
            .unwrap_or_else(|| panic!("{file}:{}: expected `- name:`", i + 1));
        let value = lines[i + 1]
            .trim()
            .strip_prefix("value:")
            .unwrap_or_else(|| panic!("{file}:{}: expected `value:`", i + 2));
        env.push((unquote(name), unquote(value)));
        i += 2;
    }
    let cmd_at = at("command:");
    let items: Vec<&str> = lines[cmd_at + 1..cmd_at + 4]
        .iter()
        .map(|l| l.trim())
        .collect();
    assert_eq!(
        items,
        ["- sh", "- -c", "- >-"],
        "{file}:{}: the command is not `sh -c` with a folded block",
        cmd_at + 2
    );
    let block_indent = indent(lines[cmd_at + 3]);
    let command = lines[cmd_at + 4..]
        .iter()
        .take_while(|l| indent(l) > block_indent && !l.trim().is_empty())
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ");
    assert!(!command.is_empty(), "{file}: an empty command");
    PodSpec {
        completions,
        env,
        command,
    }
}

/// Runs a pod's command here: in the repository (the image's working
/// directory holds its scenarios/), the `sweep` on the PATH, the manifest's
/// environment with `overrides`.
fn run_pod(spec: &PodSpec, bin_dir: &Path, overrides: &[(&str, String)]) -> Output {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let path = std::env::join_paths(
        std::iter::once(bin_dir.to_path_buf()).chain(std::env::split_paths(&path)),
    )
    .unwrap();
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(&spec.command)
        .current_dir(REPO)
        .env("PATH", path)
        .envs(spec.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .envs(overrides.iter().map(|(k, v)| (*k, v.as_str())));
    cmd.output().unwrap()
}

#[test]
fn kubernetes_indexed_job_merges_into_the_unsharded_sweep() {
    let bin = sweep_binary();
    let job = pod_spec("cluster/sweep-job.yaml");
    let merge_job = pod_spec("cluster/sweep-merge-job.yaml");
    let completions = job.completions.expect("the Job's completions");
    let shards_env = job
        .env
        .iter()
        .find(|(k, _)| k == "SHARDS")
        .map(|(_, v)| v.clone());
    assert_eq!(
        shards_env,
        Some(completions.to_string()),
        "SHARDS must equal the Job's completions"
    );
    let dir = scratch("k8s");
    let bin_dir = dir.join("bin");
    fs::create_dir_all(&bin_dir).unwrap();
    std::os::unix::fs::symlink(bin, bin_dir.join("sweep")).unwrap();
    let results = dir.join("results");
    let overrides = [
        ("SAMPLES", SAMPLES.to_string()),
        ("OUT", results.display().to_string()),
    ];
    let pod = |index: usize| {
        let mut env = overrides.to_vec();
        env.push(("JOB_COMPLETION_INDEX", index.to_string()));
        let out = run_pod(&job, &bin_dir, &env);
        assert!(
            out.status.success(),
            "pod {index}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    for index in 0..completions {
        pod(index);
    }
    let merge = || run_pod(&merge_job, &bin_dir, &overrides);
    let out = merge();
    assert!(
        out.status.success(),
        "merge: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_unsharded(&results.join("merged"), "the Indexed Job's pods");

    // A pod that did not finish: the merge prints the pod's own command.
    let lost = 5 % completions;
    fs::remove_file(results.join(format!("runs-{lost}-of-{completions}.csv"))).unwrap();
    let out = merge();
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the merge took a missing shard");
    let commands = rerun_commands(&message);
    assert_eq!(commands.len(), 1, "{message}");
    assert!(
        commands[0].contains(&format!(
            "sweep {FAMILY} --samples {SAMPLES} --shard {lost}/{completions} "
        )),
        "not the pod's command: {message}"
    );
    let rerun = PodSpec {
        completions: None,
        env: Vec::new(),
        command: commands[0].clone(),
    };
    let out = run_pod(&rerun, &bin_dir, &[]);
    assert!(
        out.status.success(),
        "rerun: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = merge();
    assert!(
        out.status.success(),
        "merge after the rerun: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_unsharded(&results.join("merged"), "the Indexed Job's pods, one rerun");

    // A shard's file cut short by a row (a copy that stopped, say): shard
    // 0/N holds sample 0 alone, one row per scheduler.
    let file = results.join(format!("runs-0-of-{completions}.csv"));
    let text = fs::read_to_string(&file).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        1 + SCHEDULERS,
        "a header and a row per scheduler"
    );
    fs::write(&file, lines[..SCHEDULERS].join("\n") + "\n").unwrap();
    let out = merge();
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the merge took a short shard");
    assert!(
        message.contains(&format!(
            "shard 0/{completions}: incomplete: runs-0-of-{completions}.csv has {} rows of {SCHEDULERS}",
            SCHEDULERS - 1
        )),
        "{message}"
    );
    assert_eq!(rerun_commands(&message).len(), 1, "{message}");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn rerun_commands_read_back_through_the_shell() {
    use robot_arm::family::Shard;
    use robot_arm::sweep::ShardPlan;
    let args: Vec<String> = [
        "./sweep",
        "fam ily's.toml",
        "--shard",
        "2/5",
        "--out",
        "$HOME/*",
        "",
        "a\"b\\c",
        "--shard=2/5",
    ]
    .map(String::from)
    .to_vec();
    let shard = Shard { index: 2, count: 5 };
    let plan = ShardPlan {
        shards: 5,
        samples: 11,
        schedulers: 3,
        rerun: ShardPlan::rerun_of_args(&args, shard),
        workdir: PathBuf::from("/tmp/a dir"),
    };
    // Samples 2 and 7 of 0..11 belong to shard 2/5; 4 and 9 to shard 4/5.
    assert_eq!(plan.rows_of(2), 2 * 3);
    assert_eq!(plan.rows_of(0), 3 * 3);
    let commands = plan.rerun_commands(&[4]);
    assert_eq!(commands.len(), 1);
    // The shell splits the command (after `cd DIR &&`) into the words
    // given, with shard 4's value in place of 2/5's.
    let (cd, command) = commands[0].split_once(" && ").unwrap();
    let words = |script: &str| {
        let out = run(Command::new("sh")
            .arg("-c")
            .arg(format!("set -- {script}; printf '%s\\n' \"$@\"")));
        String::from_utf8(out.stdout).unwrap()
    };
    assert_eq!(words(cd), "cd\n/tmp/a dir\n");
    let mut expected: Vec<String> = args.clone();
    expected[3] = "4/5".into();
    expected[8] = "--shard=4/5".into();
    assert_eq!(words(command), expected.join("\n") + "\n");
}
