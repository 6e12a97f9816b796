//! How trials are paced in wall-clock time.

use std::time::{Duration, Instant};

/// How trials are paced in wall-clock time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// One command per control period of real time (real robots, demos).
    Realtime,
    /// As fast as the backend allows: only for the in-process simulator,
    /// whose clock advances with each command.
    Fast,
}

impl Pacing {
    pub fn pacer(self) -> Box<dyn Pacer> {
        match self {
            Pacing::Realtime => Box::new(RealTime::new()),
            Pacing::Fast => Box::new(FreeRunning),
        }
    }
}

/// Decides how long each control period lasts in wall-clock time.
pub trait Pacer: Send {
    /// Called before each command; returns once the period has started.
    fn wait_period(&mut self, period_s: f64);
    /// Measured period jitter so far (s): command-to-command interval minus nominal.
    fn jitter_s(&self) -> &[f64] {
        &[]
    }
}

/// For simulated robots whose clock advances with each command: no waiting.
pub struct FreeRunning;

impl Pacer for FreeRunning {
    fn wait_period(&mut self, _period_s: f64) {}
}

/// Wall-clock pacing for real robots and the live simulator.
pub struct RealTime {
    next: Option<Instant>,
    last: Option<Instant>,
    jitter: Vec<f64>,
}

impl RealTime {
    pub fn new() -> RealTime {
        RealTime {
            next: None,
            last: None,
            jitter: Vec::new(),
        }
    }
}

impl Default for RealTime {
    fn default() -> Self {
        RealTime::new()
    }
}

impl Pacer for RealTime {
    fn wait_period(&mut self, period_s: f64) {
        let period = Duration::from_secs_f64(period_s);
        let next = *self.next.get_or_insert_with(Instant::now);
        // Sleep most of the way, then spin for the last bit: sleep alone
        // overshoots by the scheduler's granularity.
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            let left = next - now;
            if left > Duration::from_micros(400) {
                std::thread::sleep(left - Duration::from_micros(250));
            } else {
                std::hint::spin_loop();
            }
        }
        let now = Instant::now();
        if let Some(last) = self.last {
            self.jitter.push((now - last).as_secs_f64() - period_s);
        }
        self.last = Some(now);
        // Keep the schedule; if we fell behind by more than a period, restart it.
        let mut n = next + period;
        if now > n {
            n = now + period;
        }
        self.next = Some(n);
    }
    fn jitter_s(&self) -> &[f64] {
        &self.jitter
    }
}
