//! SIGTERM and SIGINT as two flags, so the daemon can say which one stopped it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The stop signals received so far (each handler only sets its flag).
#[derive(Debug, Clone)]
pub struct StopSignals {
    term: Arc<AtomicBool>,
    int: Arc<AtomicBool>,
}

impl StopSignals {
    /// Installs the SIGTERM and SIGINT handlers.
    pub fn install() -> std::io::Result<Self> {
        let term = Arc::new(AtomicBool::new(false));
        let int = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(libc::SIGTERM, Arc::clone(&term))?;
        signal_hook::flag::register(libc::SIGINT, Arc::clone(&int))?;
        Ok(StopSignals { term, int })
    }

    /// The name of a stop signal that arrived (`SIGTERM` first if both did).
    pub fn received(&self) -> Option<&'static str> {
        if self.term.load(Ordering::Relaxed) {
            Some("SIGTERM")
        } else if self.int.load(Ordering::Relaxed) {
            Some("SIGINT")
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_signal_that_arrived() {
        let signals = StopSignals::install().expect("handlers");
        assert_eq!(signals.received(), None);
        // SAFETY: raising a signal in our own process; the handler only sets a flag.
        unsafe {
            libc::raise(libc::SIGINT);
        }
        let started = std::time::Instant::now();
        while signals.received().is_none() && started.elapsed().as_secs() < 5 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(signals.received(), Some("SIGINT"));
    }
}
