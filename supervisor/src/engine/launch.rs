//! Starting and watching participants: OS processes (`sbw plant|ecu|driver` subcommands of
//! the participant executable, or a participant's own `command`) or, for tests of the
//! runtime, threads.

use crate::participant::shell::ShellOptions;
use crate::topology::{Participant, Placeholders, Role, Start};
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
    /// The command line it was started with (None for a thread).
    fn command_line(&self) -> Option<&[String]> {
        None
    }
}

/// The files a started participant reads.
#[derive(Debug, Clone, Copy)]
pub struct LaunchFiles<'a> {
    /// The scenario as run (`{scenario}`).
    pub scenario: &'a Path,
    /// The directory of the user's scenario file (`{scenario_dir}`).
    pub scenario_dir: &'a Path,
}

/// Starts participants.
pub trait Launcher {
    /// Starts the participant of `opts` (built in or its `command`) with the scenario file
    /// it should load.
    fn launch(
        &mut self,
        opts: &ShellOptions,
        files: LaunchFiles<'_>,
    ) -> anyhow::Result<Box<dyn Running>>;
}

/// The command line that starts the built-in participant `p` from `exe` (also what attach
/// mode prints): `EXE <role> --prefix P --scenario F --name N`; the shell reads everything
/// else from the scenario file.
pub fn builtin_command(exe: &Path, p: &Participant, prefix: &str, scenario: &Path) -> Vec<String> {
    vec![
        exe.display().to_string(),
        p.role.name().to_string(),
        "--prefix".into(),
        prefix.to_string(),
        "--scenario".into(),
        scenario.display().to_string(),
        "--name".into(),
        p.name.clone(),
    ]
}

/// Starts each built-in participant as `EXE <plant|ecu|driver> --prefix P --scenario F
/// --name N --parent PID`, and a participant with a `command` as that command.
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
    argv: Vec<String>,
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
    fn command_line(&self) -> Option<&[String]> {
        Some(&self.argv)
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
        opts: &ShellOptions,
        files: LaunchFiles<'_>,
    ) -> anyhow::Result<Box<dyn Running>> {
        let p = &opts.participant;
        let argv = match &p.start {
            Start::BuiltIn | Start::Attach => {
                let mut a = builtin_command(&self.exe, p, opts.prefix.as_str(), files.scenario);
                a.extend(["--parent".into(), opts.parent_pid.to_string()]);
                a
            }
            Start::Command(c) => {
                let scenario = files.scenario.display().to_string();
                let dir = files.scenario_dir.display().to_string();
                let exe = self.exe.display().to_string();
                crate::topology::expand(
                    c,
                    p,
                    &Placeholders {
                        prefix: opts.prefix.as_str(),
                        scenario: &scenario,
                        scenario_dir: &dir,
                        mode: opts.mode.name(),
                        sbw: &exe,
                        offset_us: opts.release_offset_ns / 1000,
                    },
                )
            }
        };
        let Some((program, args)) = argv.split_first() else {
            anyhow::bail!("participant {}: empty command", p.name);
        };
        let mut cmd = Command::new(program);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        let child = cmd.spawn().map_err(|e| {
            anyhow::anyhow!(
                "cannot start participant {} ({}): {e}",
                p.name,
                argv.join(" ")
            )
        })?;
        Ok(Box::new(ChildProcess {
            child,
            exited: None,
            argv,
        }))
    }
}
/// Participants as threads in this process (tests of the runtime; no process isolation).
pub struct ThreadLauncher<F>
where
    F: FnMut(
        Role,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    spawn: F,
}

impl<F> ThreadLauncher<F>
where
    F: FnMut(
        Role,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    /// `spawn(role, options, stop)` starts one shell thread.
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
        Role,
        ShellOptions,
        std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> std::thread::JoinHandle<()>,
{
    fn launch(
        &mut self,
        opts: &ShellOptions,
        _files: LaunchFiles<'_>,
    ) -> anyhow::Result<Box<dyn Running>> {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut o = opts.clone();
        o.parent_pid = 0;
        let handle = (self.spawn)(opts.participant.role, o, stop.clone());
        Ok(Box::new(ThreadParticipant {
            handle: Some(handle),
            stop,
        }))
    }
}
