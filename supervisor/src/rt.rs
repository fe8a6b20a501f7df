//! Real-time plumbing for the clock thread and the participant processes: SCHED_FIFO via
//! thread-priority, mlockall, CPU pinning, the parent-death signal and termination flags.
//!
//! Everything here degrades gracefully: a machine that refuses SCHED_FIFO or mlockall still
//! runs, and the caller gets a one-line warning to print and to put into the summary.

use std::sync::atomic::{AtomicBool, Ordering};
use thread_priority::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
    ThreadPriorityValue, ThreadSchedulePolicy,
};

/// What was asked of the current thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RtRequest {
    /// SCHED_FIFO priority 1..=99; None = stay SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    /// Lock all current and future memory (mlockall).
    pub lock_memory: bool,
    /// Pin the thread to this CPU.
    pub cpu: Option<usize>,
}

/// What was actually obtained.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtStatus {
    /// SCHED_FIFO priority in effect.
    pub fifo_priority: Option<u8>,
    /// mlockall succeeded.
    pub memory_locked: bool,
    /// CPU pinned to.
    pub cpu: Option<usize>,
    /// One line per request that was refused.
    pub warnings: Vec<String>,
}

impl RtStatus {
    /// `SCHED_FIFO 80, mlockall, cpu 1` or `SCHED_OTHER`.
    pub fn label(&self) -> String {
        let mut s = match self.fifo_priority {
            Some(p) => format!("SCHED_FIFO {p}"),
            None => "SCHED_OTHER".to_string(),
        };
        if self.memory_locked {
            s.push_str(", mlockall");
        }
        if let Some(c) = self.cpu {
            s.push_str(&format!(", cpu {c}"));
        }
        s
    }
}

/// Applies `req` to the calling thread (and mlockall to the process).
pub fn apply(req: &RtRequest) -> RtStatus {
    let mut st = RtStatus::default();
    if req.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            st.memory_locked = true;
        } else {
            st.warnings.push(format!(
                "mlockall refused ({}); page faults may add latency",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = req.cpu {
        if pin_to_cpu(cpu) {
            st.cpu = Some(cpu);
        } else {
            st.warnings.push(format!(
                "cannot pin to cpu {cpu} ({})",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(p) = req.fifo_priority {
        match set_fifo(p) {
            Ok(()) => st.fifo_priority = Some(p),
            Err(e) => st.warnings.push(format!(
                "SCHED_FIFO {p} refused ({e}); running SCHED_OTHER, timing is indicative"
            )),
        }
    }
    st
}

/// Sets SCHED_FIFO priority `p` on the calling thread.
pub fn set_fifo(p: u8) -> Result<(), String> {
    let value = ThreadPriorityValue::try_from(p.clamp(1, 99)).map_err(|e| e.to_string())?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| format!("{e:?}"))
}

/// Pins the calling thread to `cpu`; false if refused.
pub fn pin_to_cpu(cpu: usize) -> bool {
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if cpu >= 8 * std::mem::size_of::<libc::cpu_set_t>() {
            return false;
        }
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// Number of online CPUs of the machine (not of this process's affinity mask: a participant
/// started by a pinned supervisor inherits its single CPU, yet may be pinned elsewhere).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n > 0 {
        n as usize
    } else {
        1
    }
}

/// The CPUs the calling thread may run on (its affinity mask), ascending.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity fills it (size given); CPU_ISSET is
    // only called below its capacity.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        let cap = 8 * std::mem::size_of::<libc::cpu_set_t>();
        (0..cap).filter(|c| libc::CPU_ISSET(*c, &set)).collect()
    }
}

/// Lets the calling thread run on every online CPU again (undoes an inherited pin).
pub fn allow_all_cpus() {
    // SAFETY: cpu_set_t is plain data; CPU_SET is only called below its capacity.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let cap = 8 * std::mem::size_of::<libc::cpu_set_t>();
        for cpu in 0..online_cpus().min(cap) {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// Asks the kernel to send SIGTERM to this process when its parent dies, and checks the
/// parent did not die already (the race the man page warns about).
pub fn die_with_parent(expected_parent: i32) {
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes an integer signal; getppid has no preconditions.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
        if expected_parent > 0 && libc::getppid() != expected_parent {
            libc::_exit(3);
        }
    }
}

/// True if process `pid` still exists.
pub fn process_alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks existence and permission.
    pid > 0 && unsafe { libc::kill(pid, 0) == 0 }
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_terminate(_sig: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// How far the supervisor's run has got: what a second interrupt leaves unwritten.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum RunPhase {
    /// Cycles are running and being recorded.
    Recording = 0,
    /// The recording files are complete; summary.json, the plots and report.html are being
    /// written.
    Finishing = 1,
}

static PHASE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// What the second interrupt says, by [`RunPhase`] (static bytes: the handler may only call
/// async-signal-safe functions, so it cannot format).
const SECOND_INTERRUPT: [&[u8]; 2] = [
    b"sbw: interrupted again: stopped at once. Not written: the last cycles the writer had not yet flushed, the index of recording.mcap, summary.json, plots/ and report.html (signals.csv and timing.csv end at a whole row; a torn last row is ignored by sbw's readers).\n",
    b"sbw: interrupted again: stopped at once. signals.csv and timing.csv are complete; summary.json, the end of recording.mcap, plots/ and report.html may be missing.\n",
];

/// Tells the interrupt handler how far the run has got.
pub fn set_run_phase(p: RunPhase) {
    PHASE.store(p as u8, Ordering::SeqCst);
}

extern "C" fn on_interrupt(_sig: libc::c_int) {
    if TERMINATE.swap(true, Ordering::SeqCst) {
        let msg = SECOND_INTERRUPT[usize::from(PHASE.load(Ordering::SeqCst).min(1))];
        // SAFETY: write(2) and _exit(2) are async-signal-safe; msg is a static byte string.
        unsafe {
            libc::write(2, msg.as_ptr().cast(), msg.len());
            libc::_exit(1);
        }
    }
}

/// Installs handlers that set a process-wide flag on SIGINT and SIGTERM (the flag is the one
/// piece of global state: signals are process-wide); the run then stops after its current
/// cycle and writes its outputs. A second signal ends the process at once, saying what was
/// not written ([`set_run_phase`]). Returns the flag.
pub fn termination_flag() -> &'static AtomicBool {
    install_handler(&[libc::SIGINT, libc::SIGTERM], on_interrupt);
    &TERMINATE
}

/// As [`termination_flag`], for participant processes: SIGTERM sets the flag, SIGINT is
/// ignored (Ctrl-C goes to the whole process group; the supervisor stops the participants
/// with a Stop tick so that they finish their cycle and leave their resources clean).
pub fn participant_termination_flag() -> &'static AtomicBool {
    // SAFETY: SIG_IGN is a valid disposition for SIGINT.
    unsafe { libc::signal(libc::SIGINT, libc::SIG_IGN) };
    install(&[libc::SIGTERM]);
    &TERMINATE
}

fn install(sigs: &[libc::c_int]) {
    install_handler(sigs, on_terminate);
}

fn install_handler(sigs: &[libc::c_int], handler: extern "C" fn(libc::c_int)) {
    for &s in sigs {
        // SAFETY: both handlers only touch atomics and call async-signal-safe functions.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = handler as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            sa.sa_flags = 0;
            libc::sigaction(s, &sa, std::ptr::null_mut());
        }
    }
}

/// The timer slack of the calling thread \[ns\] (PR_GET_TIMERSLACK).
pub fn timer_slack_ns() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no pointers.
    let r = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    r.max(0) as u64
}

/// Sets the calling thread's timer slack to 1 ns (the default 50 us is added to every
/// non-real-time sleep).
pub fn minimise_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an integer.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// Names the calling thread (what `ps -L`, `top` and `/proc/<pid>/comm` show; at most 15
/// bytes are kept). A participant's process is named after the participant (`sbw-ecu_a`).
pub fn set_thread_name(name: &str) {
    let mut buf = [0u8; 16];
    let n = name.len().min(15);
    buf[..n].copy_from_slice(&name.as_bytes()[..n]);
    // SAFETY: PR_SET_NAME reads a NUL-terminated string of at most 16 bytes from `buf`,
    // which is 16 bytes with a NUL at index n <= 15.
    unsafe { libc::prctl(libc::PR_SET_NAME, buf.as_ptr() as libc::c_ulong, 0, 0, 0) };
}

/// Puts the calling thread in the normal time-sharing class. A thread inherits the policy
/// of the thread that spawned it; a recorder, progress or figure thread spawned from the
/// SCHED_FIFO clock thread would otherwise compete with the 1 kHz loop for the CPU.
pub fn demote_to_normal_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pthread_setschedparam on the calling thread with a valid, initialised
    // parameter; failure only leaves the policy as it was.
    unsafe {
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param);
    }
}

/// Holds a PM QoS request on `/dev/cpu_dma_latency` for as long as it lives (the kernel drops
/// the request when the file is closed): CPUs then stay out of idle states whose exit takes
/// longer than the value. `cyclictest` holds 0 us for its run; a realtime run does the same
/// (`timing.cpu_dma_latency_us`) so that its figures and cyclictest's are measured alike.
pub struct CpuDmaLatency {
    _file: std::fs::File,
}

impl CpuDmaLatency {
    /// Requests at most `us` of idle-exit latency.
    pub fn hold(us: u32) -> std::io::Result<Self> {
        use std::io::Write;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")?;
        // The interface takes a binary s32 (a text value also works, but only in hex).
        file.write_all(&(us.min(i32::MAX as u32) as i32).to_ne_bytes())?;
        Ok(Self { _file: file })
    }
}
