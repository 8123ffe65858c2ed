//! `scripts/slurm/` on a real Slurm: a single-node cluster started here from Debian's packages
//! (`slurmctld slurmd slurm-client munge`, installed with apt-get when missing), listening on
//! loopback only, with its configuration, state and logs in a temporary folder and ports that
//! were free. `submit.sh` queues a 2-task array of a small campaign and the dependent merge job;
//! the merged folder must equal a single-machine campaign's, byte for byte. The daemons this
//! test started are stopped by their pid at the end.
//!
//! Skipped, saying why, when not root or when the packages cannot be installed (no network, no
//! apt). `EHC_SLURM_TEST=require` turns those skips into failures (for CI that must run it).
use crate::common;

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const PACKAGES: [&str; 4] = ["slurmctld", "slurmd", "slurm-client", "munge"];

fn skip(why: &str) {
    if std::env::var("EHC_SLURM_TEST").is_ok_and(|v| v == "require") {
        panic!("the local Slurm test cannot run: {why}");
    }
    eprintln!("SKIPPED slurm_local: {why}");
}

fn sh(cmd: &str, args: &[&str]) -> std::io::Result<std::process::Output> {
    Command::new(cmd).args(args).stdin(Stdio::null()).output()
}

fn installed(pkg: &str) -> bool {
    sh("dpkg-query", &["-W", "-f=${Status}", pkg])
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
}

/// Install the missing packages; `Err` says why not.
fn install() -> Result<(), String> {
    let missing: Vec<&str> = PACKAGES.iter().copied().filter(|p| !installed(p)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!("slurm_local: installing {}", missing.join(" "));
    let run = |args: &[&str]| -> Result<(), String> {
        let o = Command::new("apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("apt-get: {e}"))?;
        if o.status.success() {
            Ok(())
        } else {
            Err(format!("apt-get {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim()))
        }
    };
    let mut args = vec!["install", "-y", "-q", "--no-install-recommends"];
    args.extend(&missing);
    if run(&args).is_err() {
        run(&["update", "-qq"])?;
        run(&args)?;
    }
    Ok(())
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn wait_for(limit: Duration, what: &str, mut done: impl FnMut() -> bool) -> Result<(), String> {
    let start = Instant::now();
    while !done() {
        if start.elapsed() > limit {
            return Err(format!("gave up waiting {limit:?} for {what}"));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}

/// Daemons started by this test, stopped by pid when it ends (pass or fail).
struct Daemons {
    pid_files: Vec<PathBuf>,
}

impl Drop for Daemons {
    fn drop(&mut self) {
        for p in self.pid_files.iter().rev() {
            if let Ok(pid) = std::fs::read_to_string(p) {
                let _ = sh("kill", &[pid.trim()]);
            }
        }
    }
}

fn logs(dir: &Path) -> String {
    ["slurmctld.log", "slurmd.log"]
        .iter()
        .map(|f| format!("--- {f}\n{}", std::fs::read_to_string(dir.join(f)).unwrap_or_default()))
        .collect()
}

#[test]
fn a_slurm_array_of_shards_then_a_merge_job_equals_one_machine() {
    if sh("id", &["-u"]).map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string()).ok().as_deref()
        != Some("0")
    {
        return skip("not root (starting slurmd and munged needs root)");
    }
    if let Err(why) = install() {
        return skip(&format!("the Slurm packages cannot be installed: {why}"));
    }
    let root = common::temp_dir("slurm");
    std::fs::set_permissions(&root, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let mut daemons = Daemons { pid_files: Vec::new() };

    // munge: reuse a running munged, else start one (as user munge) and stop it afterwards.
    if !sh("munge", &["-n"]).is_ok_and(|o| o.status.success()) {
        let _ = sh("install", &["-d", "-o", "munge", "-g", "munge", "-m", "0755", "/run/munge"]);
        if !Path::new("/etc/munge/munge.key").exists() {
            sh("mungekey", &["--create"]).unwrap();
            sh("chown", &["munge:munge", "/etc/munge/munge.key"]).unwrap();
        }
        let o = sh("runuser", &["-u", "munge", "--", "/usr/sbin/munged"]).unwrap();
        assert!(o.status.success(), "munged: {}", String::from_utf8_lossy(&o.stderr));
        daemons.pid_files.push("/run/munge/munged.pid".into());
        wait_for(Duration::from_secs(10), "munged", || {
            sh("munge", &["-n"]).is_ok_and(|o| o.status.success())
        })
        .unwrap();
    }

    // A one-node cluster on loopback, everything under `root`.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    // MiB for jobs (the scripts ask for memory): the machine's, less 1 GiB.
    let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
    let total_kib: u64 = meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemTotal:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(4 << 20);
    let memory_mib = (total_kib / 1024).saturating_sub(1024).max(1024);
    let (ctld_port, d_port) = (free_port(), free_port());
    for d in ["state", "spool"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    let conf = root.join("slurm.conf");
    let r = root.display();
    std::fs::write(
        &conf,
        format!(
            "ClusterName=ehctest\nSlurmctldHost=localhost(127.0.0.1)\nSlurmctldPort={ctld_port}\nSlurmdPort={d_port}\n\
             CommunicationParameters=NoInAddrAny\nSlurmUser=root\nAuthType=auth/munge\nCredType=cred/munge\nProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             SchedulerType=sched/backfill\nMpiDefault=none\nReturnToService=2\n\
             StateSaveLocation={r}/state\nSlurmdSpoolDir={r}/spool\n\
             SlurmctldPidFile={r}/slurmctld.pid\nSlurmdPidFile={r}/slurmd.pid\n\
             SlurmctldLogFile={r}/slurmctld.log\nSlurmdLogFile={r}/slurmd.log\n\
             JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\nInactiveLimit=0\nMinJobAge=300\nKillWait=5\nWaittime=0\n\
             NodeName=localhost NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory_mib} State=UNKNOWN\n\
             PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n"
        ),
    )
    .unwrap();
    let conf_s = conf.to_str().unwrap().to_string();
    let slurm = |cmd: &str, args: &[&str]| {
        Command::new(cmd).args(args).env("SLURM_CONF", &conf_s).stdin(Stdio::null()).output().unwrap()
    };
    for (daemon, args) in
        [("slurmctld", vec!["-f", &conf_s]), ("slurmd", vec!["-f", &conf_s, "-N", "localhost"])]
    {
        let o = slurm(daemon, &args);
        assert!(o.status.success(), "{daemon}: {}\n{}", String::from_utf8_lossy(&o.stderr), logs(&root));
        daemons.pid_files.push(root.join(format!("{daemon}.pid")));
    }
    wait_for(Duration::from_secs(60), "the node to be idle", || {
        String::from_utf8_lossy(&slurm("sinfo", &["-h", "-n", "localhost", "-o", "%T"]).stdout).trim()
            == "idle"
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", logs(&root)));

    // The campaign: 2 shards of 2 short runs, through the project's submit script.
    let bin = env!("CARGO_BIN_EXE_ehc");
    let out = root.join("campaign");
    let args = ["--runs", "4", "--seed", "700", "--duration", "60"];
    let mut submit = vec!["--shards", "2", "--cpus", "1", "--bin", bin, "--out", out.to_str().unwrap()];
    submit.extend(args);
    let job_log = format!("--output={r}/%x-%j.log");
    submit.extend(["--", &job_log]);
    let o = Command::new("scripts/slurm/submit.sh")
        .args(&submit)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("SLURM_CONF", &conf_s)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "submit.sh: {said}{}", String::from_utf8_lossy(&o.stderr));
    let merge_job = said.split("merge job ").nth(1).and_then(|t| t.split_whitespace().next());
    let merge_job = merge_job.unwrap_or_else(|| panic!("no merge job id in: {said}")).to_string();
    wait_for(Duration::from_secs(900), "the array and the merge job", || {
        slurm("squeue", &["-h"]).stdout.is_empty()
    })
    .unwrap();
    let merged = out.join("merged");
    let job_logs = || -> String {
        std::fs::read_dir(&root)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("ehc-")))
            .map(|p| format!("--- {}\n{}", p.display(), std::fs::read_to_string(&p).unwrap_or_default()))
            .collect()
    };
    assert!(
        merged.join("summary.json").exists(),
        "merge job {merge_job} wrote nothing\n{}{}",
        job_logs(),
        logs(&root)
    );

    // The same campaign on one machine.
    let single = root.join("single");
    let mut one = vec!["campaign", "--jobs", "2", "--out", single.to_str().unwrap()];
    one.extend(args);
    let o = common::ehc(&one);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["summary.json", "map.png", "time_to_expel.png", "min_distance.png", "trajectory_match.png"] {
        assert!(
            std::fs::read(single.join(f)).unwrap() == std::fs::read(merged.join(f)).unwrap(),
            "{f} of the Slurm campaign differs from the single-machine one"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("summary.json")).unwrap()).unwrap();
    assert_eq!((summary["runs"].as_u64(), summary["complete"].as_bool()), (Some(4), Some(true)));
}
