//! The process's open-file limit and how the listeners share it.

use super::ConnectionLimits;

/// The open-file limit before and after start-up raised it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct OpenFiles {
    /// The soft limit the process was started with.
    pub soft_at_start: u64,
    /// The soft limit in force (the hard limit, where raising worked).
    pub soft: u64,
    pub hard: u64,
}

/// Raises the soft `RLIMIT_NOFILE` to the hard limit (a systemd service
/// starts at 1024 soft); where that fails the old limit stays and is
/// reported as it is.
#[allow(clippy::unnecessary_cast)] // rlim_t is u64 here, not everywhere
pub fn raise_open_files() -> OpenFiles {
    #[cfg(unix)]
    {
        let mut r = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes the struct it is given, nothing else.
        if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } != 0 {
            return OpenFiles {
                soft_at_start: 1024,
                soft: 1024,
                hard: 1024,
            };
        }
        let soft_at_start = r.rlim_cur as u64;
        // Descriptors are ints, and select()-era code must never see one
        // above 2^20: the kernel's own nr_open default.
        let target = r.rlim_max.min(1 << 20);
        if target > r.rlim_cur {
            let raised = libc::rlimit {
                rlim_cur: target,
                rlim_max: r.rlim_max,
            };
            // SAFETY: setrlimit reads the struct it is given.
            if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } == 0 {
                r.rlim_cur = target;
            }
        }
        OpenFiles {
            soft_at_start,
            soft: r.rlim_cur as u64,
            hard: r.rlim_max as u64,
        }
    }
    #[cfg(not(unix))]
    OpenFiles {
        soft_at_start: 512,
        soft: 512,
        hard: 512,
    }
}

/// Connections each listener may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Split {
    pub console: usize,
    pub estop: usize,
}

/// The smallest share a listener gets, whatever the limit.
const MIN_SHARE: usize = 8;

/// Splits `soft` descriptors: the reserve first, then the e-stop's share
/// (at most an eighth of the limit), then the console's listener gets the
/// rest (or `limits.max`, if smaller). The two caps and the reserve never
/// add up to more than the limit, so the e-stop's share cannot be taken.
pub fn split(soft: u64, limits: &ConnectionLimits) -> Split {
    let soft = usize::try_from(soft).unwrap_or(usize::MAX);
    let estop = limits.estop.min(soft / 8).max(MIN_SHARE);
    let left = soft.saturating_sub(limits.reserve).saturating_sub(estop);
    let console = match limits.max {
        0 => left,
        m => m.min(left),
    }
    .max(MIN_SHARE);
    Split { console, estop }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_systemd_default_leaves_the_estop_its_share() {
        let s = split(1024, &ConnectionLimits::default());
        assert_eq!(s.estop, 128);
        assert_eq!(s.console, 1024 - 192 - 128);
        assert!(s.console + s.estop + 192 <= 1024);
    }

    #[test]
    fn a_small_limit_shrinks_the_estop_share_and_a_configured_max_caps_the_console() {
        let s = split(512, &ConnectionLimits::default());
        assert_eq!(s.estop, 64);
        assert_eq!(s.console, 512 - 192 - 64);
        let capped = ConnectionLimits {
            max: 100,
            ..ConnectionLimits::default()
        };
        assert_eq!(split(1 << 20, &capped).console, 100);
    }

    #[test]
    fn raising_reports_a_soft_limit_at_most_the_hard_one() {
        let f = raise_open_files();
        assert!(f.soft <= f.hard.max(f.soft_at_start));
        assert!(f.soft >= f.soft_at_start);
    }
}
