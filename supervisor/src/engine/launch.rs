//! Starting and watching participants: OS processes (`sbw plant|ecu|driver` subcommands of
//! the participant executable) or, for tests of the runtime, threads.

use crate::participant::shell::ShellOptions;
use crate::scenario::Mode;
use bus_types::ParticipantId;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A started participant.
pub trait Running: Send {
    /// Process id, when it is a process.
    fn pid(&self) -> Option<i32>;
    /// Some(description) once it has exited ("exited with status 3", "killed by signal 9").
    fn poll_exit(&mut self) -> Option<String>;
    /// Asks it to stop (SIGTERM); it should finish its cycle and leave.
    fn terminate(&mut self);
    /// Waits up to `timeout` for it to exit; true if it did.
    fn wait_exit(&mut self, timeout: Duration) -> bool;
    /// Ends it for sure (SIGKILL) and reaps it.
    fn kill(&mut self);
}

/// Starts participants.
pub trait Launcher {
    /// Starts `who` with the shell options and the scenario file it should load.
    fn launch(
        &mut self,
        who: ParticipantId,
        opts: &ShellOptions,
        scenario_file: &Path,
    ) -> anyhow::Result<Box<dyn Running>>;
}

/// Starts each participant as `EXE <plant|ecu|driver> --prefix P --scenario F --mode M ...`.
pub struct ProcessLauncher {
    exe: PathBuf,
}

impl ProcessLauncher {
    /// Participants are subcommands of `exe`.
    pub fn new(exe: PathBuf) -> Self {
        Self { exe }
    }
}

struct ChildProcess {
    child: Child,
    exited: Option<String>,
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!(
            "was killed by signal {s}{}",
            if s == libc::SIGKILL { " (SIGKILL)" } else { "" }
        ),
        _ => "exited".to_string(),
    }
}

impl Running for ChildProcess {
    fn pid(&self) -> Option<i32> {
        if self.exited.is_some() {
            None
        } else {
            Some(self.child.id() as i32)
        }
    }
    fn poll_exit(&mut self) -> Option<String> {
        if self.exited.is_none() {
            if let Ok(Some(st)) = self.child.try_wait() {
                self.exited = Some(describe(st));
            }
        }
        self.exited.clone()
    }
    fn terminate(&mut self) {
        if self.poll_exit().is_none() {
            crate::faults::send_signal(self.child.id() as i32, libc::SIGTERM);
        }
    }
    fn wait_exit(&mut self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        loop {
            if self.poll_exit().is_some() {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    fn kill(&mut self) {
        if self.poll_exit().is_none() {
            // SIGCONT first: a frozen (SIGSTOPped) child still dies of SIGKILL, but be explicit.
            let _ = self.child.kill();
            let _ = self.child.wait();
            self.exited = Some("was killed by the supervisor".into());
        }
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

impl Launcher for ProcessLauncher {
    fn launch(
        &mut self,
        who: ParticipantId,
        opts: &ShellOptions,
        scenario_file: &Path,
    ) -> anyhow::Result<Box<dyn Running>> {
        let mut cmd = Command::new(&self.exe);
        cmd.arg(crate::participant::role_name(who))
            .arg("--prefix")
            .arg(opts.prefix.as_str())
            .arg("--scenario")
            .arg(scenario_file)
            .arg("--mode")
            .arg(opts.mode.name())
            .arg("--parent")
            .arg(opts.parent_pid.to_string())
            .arg("--spin-us")
            .arg((opts.wait.spin_ns / 1000).to_string())
            .arg("--hang-timeout-ms")
            .arg((opts.hang_timeout_ns / 1_000_000).to_string())
            .arg("--window")
            .arg(opts.lockstep_window.to_string());
        if let Some(p) = opts.rt.fifo_priority {
            cmd.arg("--priority").arg(p.to_string());
        }
        // `timing.cpus` pins in lockstep too (a pinned lockstep run keeps its hand-offs
        // between the same two cores).
        if let Some(c) = opts.rt.cpu {
            cmd.arg("--cpu").arg(c.to_string());
        }
        if opts.mode == Mode::Realtime {
            if opts.release_offset_ns > 0 {
                cmd.arg("--offset-us")
                    .arg((opts.release_offset_ns / 1000).to_string());
            }
            if opts.rt.lock_memory {
                cmd.arg("--lock-memory");
            }
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        let child = cmd.spawn().map_err(|e| {
            anyhow::anyhow!(
                "cannot start the {} process ({}): {e}",
                crate::participant::role_name(who),
                self.exe.display()
            )
        })?;
        Ok(Box::new(ChildProcess {
            child,
            exited: None,
        }))
    }
}

/// Participants as threads in this process (tests of the runtime; no process isolation).
pub struct ThreadLauncher<F>
where
    F: FnMut(
        ParticipantId,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    spawn: F,
}

impl<F> ThreadLauncher<F>
where
    F: FnMut(
        ParticipantId,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    /// `spawn(who, options, stop)` starts one shell thread.
    pub fn new(spawn: F) -> Self {
        Self { spawn }
    }
}

struct ThreadParticipant {
    handle: Option<std::thread::JoinHandle<()>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Running for ThreadParticipant {
    fn pid(&self) -> Option<i32> {
        None
    }
    fn poll_exit(&mut self) -> Option<String> {
        match &self.handle {
            Some(h) if !h.is_finished() => None,
            _ => Some("thread ended".into()),
        }
    }
    fn terminate(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    fn wait_exit(&mut self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while self.poll_exit().is_none() {
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        true
    }
    fn kill(&mut self) {
        self.terminate();
        self.wait_exit(Duration::from_secs(5));
    }
}

impl<F> Launcher for ThreadLauncher<F>
where
    F: FnMut(
        ParticipantId,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    fn launch(
        &mut self,
        who: ParticipantId,
        opts: &ShellOptions,
        _scenario_file: &Path,
    ) -> anyhow::Result<Box<dyn Running>> {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut o = opts.clone();
        o.parent_pid = 0;
        let handle = (self.spawn)(who, o, stop.clone());
        Ok(Box::new(ThreadParticipant {
            handle: Some(handle),
            stop,
        }))
    }
}
