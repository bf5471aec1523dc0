//! The operating-system side: the monotonic clock, absolute sleeps and the optional real-time
//! settings (each reported as granted or refused, never required).
#![allow(unsafe_code)]

use core::mem::MaybeUninit;

/// Nanoseconds on `CLOCK_MONOTONIC` (never jumps, unaffected by NTP steps).
#[inline]
pub fn now_ns() -> i64 {
    let mut ts = MaybeUninit::<libc::timespec>::uninit();
    // SAFETY: clock_gettime writes the timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, ts.as_mut_ptr());
        let ts = ts.assume_init();
        ts.tv_sec * 1_000_000_000 + ts.tv_nsec
    }
}

/// Sleeps until the absolute monotonic time `t_ns` (`clock_nanosleep`, `TIMER_ABSTIME`).
/// Absolute deadlines make the period drift-free: the time spent in the cycle and the sleep
/// overshoot never accumulate. Restarts after a signal.
#[inline]
pub fn sleep_until(t_ns: i64) {
    let ts = libc::timespec {
        tv_sec: t_ns.div_euclid(1_000_000_000),
        tv_nsec: t_ns.rem_euclid(1_000_000_000),
    };
    loop {
        // SAFETY: the timespec is valid; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Busy-waits until `t_ns`; returns the time read when it passed.
#[inline]
pub fn spin_until(t_ns: i64) -> i64 {
    loop {
        let now = now_ns();
        if now >= t_ns {
            return now;
        }
        core::hint::spin_loop();
    }
}

/// Which real-time settings to ask for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RtRequest {
    /// `SCHED_FIFO` with this priority (1..=99) for the loop thread.
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` (undone with `munlockall` after the run).
    pub lock_memory: bool,
    /// Pin the loop thread to this CPU.
    pub cpu: Option<usize>,
    /// Hold `/dev/cpu_dma_latency` at this many microseconds for the run (PM QoS; 0 keeps
    /// idle CPUs out of halt states, whose exit costs tens of microseconds in a VM).
    pub cpu_dma_latency_us: Option<i32>,
}

/// The outcome of one requested setting.
#[derive(Debug, Clone, PartialEq)]
pub enum Grant {
    /// Not asked for.
    NotRequested,
    /// Granted.
    Granted,
    /// Refused; the OS error.
    Refused(String),
}

impl Grant {
    /// "not_requested", "granted" or "refused".
    pub fn name(&self) -> &'static str {
        match self {
            Grant::NotRequested => "not_requested",
            Grant::Granted => "granted",
            Grant::Refused(_) => "refused",
        }
    }

    /// The OS error for a refusal, else empty.
    pub fn detail(&self) -> &str {
        match self {
            Grant::Refused(e) => e,
            _ => "",
        }
    }
}

/// What the OS granted for the loop thread.
#[derive(Debug, Clone, PartialEq)]
pub struct RtReport {
    /// `SCHED_FIFO`.
    pub fifo: Grant,
    /// `mlockall`.
    pub lock_memory: Grant,
    /// CPU affinity.
    pub cpu: Grant,
    /// Timer slack 1 ns (`PR_SET_TIMERSLACK`; the default 50 us slack would delay every
    /// wake-up of a normal thread). Always attempted in real-time mode.
    pub timer_slack: Grant,
    /// The PM QoS request on `/dev/cpu_dma_latency`.
    pub cpu_dma_latency: Grant,
    /// The open PM QoS file descriptor (the request lasts while it is open), or -1.
    pub qos_fd: i32,
}

impl Default for RtReport {
    fn default() -> Self {
        Self {
            fifo: Grant::NotRequested,
            lock_memory: Grant::NotRequested,
            cpu: Grant::NotRequested,
            timer_slack: Grant::NotRequested,
            cpu_dma_latency: Grant::NotRequested,
            qos_fd: -1,
        }
    }
}

fn last_os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

fn from_rc(rc: libc::c_int) -> Grant {
    if rc == 0 {
        Grant::Granted
    } else {
        Grant::Refused(last_os_error())
    }
}

/// Applies the requested settings to the calling thread (and, for memory locking, the
/// process). Nothing here is fatal: the loop runs with whatever was granted.
pub fn apply(req: &RtRequest, realtime: bool) -> RtReport {
    let mut rep = RtReport::default();
    if realtime {
        // SAFETY: prctl with PR_SET_TIMERSLACK takes an integer argument.
        rep.timer_slack = from_rc(unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1, 0, 0, 0) });
    }
    if let Some(cpu) = req.cpu {
        let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
        rep.cpu = if cpu >= libc::CPU_SETSIZE as usize {
            Grant::Refused(format!("cpu {cpu} out of range"))
        } else {
            // SAFETY: cpu_set_t is plain data; CPU_SET stays within CPU_SETSIZE (checked).
            unsafe {
                let mut set = MaybeUninit::<libc::cpu_set_t>::zeroed().assume_init();
                libc::CPU_ZERO(&mut set);
                libc::CPU_SET(cpu, &mut set);
                match from_rc(libc::sched_setaffinity(
                    0,
                    core::mem::size_of::<libc::cpu_set_t>(),
                    &set,
                )) {
                    Grant::Refused(e) => Grant::Refused(format!("{e} ({ncpu} CPUs available)")),
                    g => g,
                }
            }
        };
    }
    if let Some(prio) = req.fifo_priority {
        rep.fifo = if !(1..=99).contains(&prio) {
            Grant::Refused(format!("priority {prio} outside 1..=99"))
        } else {
            let param = libc::sched_param {
                sched_priority: prio,
            };
            // SAFETY: valid parameter struct; 0 = the calling thread.
            from_rc(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) })
        };
    }
    if let Some(us) = req.cpu_dma_latency_us {
        // SAFETY: a NUL-terminated path; the write reads 4 bytes from a live i32.
        unsafe {
            let fd = libc::open(c"/dev/cpu_dma_latency".as_ptr(), libc::O_WRONLY);
            if fd < 0 {
                rep.cpu_dma_latency = Grant::Refused(last_os_error());
            } else {
                let v: i32 = us.max(0);
                let n = libc::write(fd, (&v as *const i32).cast(), 4);
                if n == 4 {
                    rep.cpu_dma_latency = Grant::Granted;
                    rep.qos_fd = fd;
                } else {
                    rep.cpu_dma_latency = Grant::Refused(last_os_error());
                    libc::close(fd);
                }
            }
        }
    }
    if req.lock_memory {
        // SAFETY: plain flags.
        rep.lock_memory = from_rc(unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) });
    }
    rep
}

/// Undoes the process-wide part of [`apply`] (memory locking); thread settings end with the
/// loop thread.
pub fn release(rep: &RtReport) {
    if rep.qos_fd >= 0 {
        // SAFETY: the descriptor was opened by apply() and is closed once, here.
        unsafe {
            libc::close(rep.qos_fd);
        }
    }
    if rep.lock_memory == Grant::Granted {
        // SAFETY: no arguments.
        unsafe {
            libc::munlockall();
        }
    }
}

/// Touches every page of a buffer so that the loop never takes a first-touch page fault
/// (a zeroed allocation may be lazily mapped).
pub fn prefault<T: Copy>(buf: &mut [T], value: T) {
    let step = (4096 / core::mem::size_of::<T>().max(1)).max(1);
    let mut i = 0;
    while i < buf.len() {
        // SAFETY: i < len; a volatile write cannot be elided.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr().add(i), value) };
        i += step;
    }
    buf.fill(value);
}

/// Touches `bytes` of stack below the caller so the loop's stack pages are mapped.
#[inline(never)]
pub fn prefault_stack() {
    let mut buf = [0u8; 64 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: in bounds.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    core::hint::black_box(&buf);
}
