//! Real-time scheduling for the control thread: SCHED_FIFO and locked
//! memory where the OS permits them, a clean fallback where it does not.

use serde::Serialize;

/// What the control thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeRequest {
    /// Ask for SCHED_FIFO at all.
    pub enabled: bool,
    /// SCHED_FIFO priority, 1–99. 80 sits above interrupt threads' default
    /// (50) and below the kernel's watchdogs (99).
    pub priority: i32,
    /// `mlockall(MCL_CURRENT)` when the control thread starts, so what it
    /// runs on (code, its stack, the heap so far) never waits on a page
    /// fault; memory allocated later (reports, plots, downloads) is not
    /// locked, so the locked size stays that of the start.
    pub lock_memory: bool,
}

impl Default for RealtimeRequest {
    fn default() -> Self {
        RealtimeRequest {
            enabled: true,
            priority: 80,
            lock_memory: true,
        }
    }
}

/// What the control thread got, for `/api/status`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RealtimeStatus {
    /// `fifo` or `normal`.
    pub scheduling: String,
    pub priority: Option<i32>,
    pub memory_locked: bool,
    /// Why real-time scheduling or memory locking was not used.
    pub fallback_reason: Option<String>,
}

/// Applies `request` to the calling thread.
pub fn enter_realtime(request: &RealtimeRequest) -> RealtimeStatus {
    let mut status = RealtimeStatus {
        scheduling: "normal".into(),
        ..RealtimeStatus::default()
    };
    if !request.enabled {
        status.fallback_reason = Some("disabled in the config".into());
        return status;
    }
    let mut reasons = Vec::new();
    #[cfg(target_os = "linux")]
    {
        let priority = request.priority.clamp(1, 99);
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscalls on the calling thread with a valid parameter.
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            status.scheduling = "fifo".into();
            status.priority = Some(priority);
        } else {
            reasons.push(format!("SCHED_FIFO refused: {}", std::io::Error::from_raw_os_error(rc)));
        }
        if request.lock_memory {
            // SAFETY: mlockall takes flags only.
            if unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0 {
                status.memory_locked = true;
            } else {
                reasons.push(format!("mlockall refused: {}", std::io::Error::last_os_error()));
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    reasons.push("real-time scheduling is implemented for Linux only".into());
    if !reasons.is_empty() {
        status.fallback_reason = Some(reasons.join("; "));
    }
    status
}

/// Lowers the calling thread to nice 10, once per thread: bulk work (IK
/// plans, plots, reports) then yields the CPU to the HTTP runtime (the
/// e-stop's path) and to everything else. Threads it starts (Mesa's
/// renderer threads) inherit it.
pub fn bulk_priority() {
    thread_local! {
        static DONE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }
    DONE.with(|done| {
        if done.replace(true) {
            return;
        }
        #[cfg(target_os = "linux")]
        {
            // SAFETY: gettid and setpriority on the calling thread only.
            let rc = unsafe {
                let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
                libc::setpriority(libc::PRIO_PROCESS, tid, 10)
            };
            if rc != 0 {
                tracing::debug!(error = %std::io::Error::last_os_error(), "bulk work keeps its priority");
            }
        }
    });
}
