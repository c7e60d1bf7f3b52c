//! Cooperative interruption of long computations.
//!
//! A long loop (a simulation step with millions of substeps, a propagation over
//! a huge horizon, a batch filter over a long log) holds a [`Poll`] and calls
//! [`Poll::tick`] once per iteration. Every few thousand ticks it reads the
//! clock, and at most every [`PERIOD`] it asks the host whether the user asked
//! to stop (the Python bindings check for a pending Ctrl-C). An interrupted
//! computation returns [`FimError::Interrupted`] before it commits anything, so
//! an interrupted filter is left exactly as it was.
//!
//! Without a host hook (plain Rust use) `tick` only counts.

use crate::error::{FimError, Result};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// How often the host is asked at most.
pub const PERIOD: Duration = Duration::from_millis(50);
/// Ticks between clock reads.
const TICKS: u32 = 1 << 10;

/// Asks the host whether to stop; `true` interrupts the computation.
pub type Hook = fn() -> bool;

static HOOK: OnceLock<Hook> = OnceLock::new();

/// Install the host's hook (once per process; later calls are ignored).
pub fn set_hook(hook: Hook) {
    let _ = HOOK.set(hook);
}

/// The polling state of one long computation.
#[derive(Debug)]
pub struct Poll {
    countdown: u32,
    last: Instant,
}

impl Default for Poll {
    fn default() -> Self {
        Self::new()
    }
}

impl Poll {
    pub fn new() -> Self {
        Self {
            countdown: TICKS,
            last: Instant::now(),
        }
    }

    /// Count one unit of work; `Err(Interrupted)` if the host asked to stop.
    #[inline]
    pub fn tick(&mut self) -> Result<()> {
        self.countdown -= 1;
        if self.countdown > 0 {
            return Ok(());
        }
        self.countdown = TICKS;
        self.ask()
    }

    #[cold]
    fn ask(&mut self) -> Result<()> {
        let Some(hook) = HOOK.get() else {
            return Ok(());
        };
        if self.last.elapsed() < PERIOD {
            return Ok(());
        }
        self.last = Instant::now();
        if hook() {
            Err(FimError::Interrupted)
        } else {
            Ok(())
        }
    }
}
