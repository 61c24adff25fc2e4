//! Progress of long work, reported to an observer the caller chooses.
//!
//! The libraries only count: a [`Progress`] observer is told, per named stage, how many
//! units of a known total are done (`optimize`: the sweep's speeds, the time-optimal
//! solve, the SCP iterations; `fleet`: samples; `validate-set`: files; `check
//! --endurance`: the usable charge drawn). Drawing bars is the caller's business (the
//! CLI uses indicatif on stderr); nothing here touches a terminal, and no result depends
//! on the observer.

use std::sync::Mutex;

/// Receives progress reports. Called from any thread; for one stage, the `done` values
/// a [`Counter`] hands over never decrease and the last one equals `total`.
pub trait Progress: Sync {
    /// `done` of `total` units of `stage` are finished.
    fn update(&self, stage: &str, done: u64, total: u64);
}

/// The observer that ignores every report (the default of the library entry points).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    #[inline]
    fn update(&self, _stage: &str, _done: u64, _total: u64) {}
}

impl<F: Fn(&str, u64, u64) + Sync> Progress for F {
    fn update(&self, stage: &str, done: u64, total: u64) {
        self(stage, done, total)
    }
}

/// A count of one stage shared by worker threads: each [`Counter::add`] reports the new
/// count under a lock, so the observer sees the counts in increasing order whatever the
/// threads' scheduling.
pub struct Counter<'a> {
    progress: &'a dyn Progress,
    stage: &'a str,
    total: u64,
    done: Mutex<u64>,
}

impl<'a> Counter<'a> {
    /// A count of `total` units of `stage`, reported to `progress` (starting at 0).
    pub fn new(progress: &'a dyn Progress, stage: &'a str, total: u64) -> Self {
        progress.update(stage, 0, total);
        Self {
            progress,
            stage,
            total,
            done: Mutex::new(0),
        }
    }

    /// `n` more units are done (the count stops at the total).
    pub fn add(&self, n: u64) {
        if let Ok(mut d) = self.done.lock() {
            *d = (*d + n).min(self.total);
            self.progress.update(self.stage, *d, self.total);
        }
    }

    /// Sets the count to `done` if that is more than it was (the count stops at the
    /// total).
    pub fn raise_to(&self, done: u64) {
        if let Ok(mut d) = self.done.lock() {
            if done > *d {
                *d = done.min(self.total);
                self.progress.update(self.stage, *d, self.total);
            }
        }
    }

    /// The stage is over: the count jumps to the total (e.g. an iteration limit that
    /// was not needed).
    pub fn finish(&self) {
        self.raise_to(self.total);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn counter_reports_increasing_counts_up_to_the_total_from_many_threads() {
        let seen = Mutex::new(Vec::new());
        let obs = |stage: &str, done: u64, total: u64| {
            seen.lock().unwrap().push((stage.to_owned(), done, total));
        };
        let c = Counter::new(&obs, "files", 500);
        (0..500).into_par_iter().for_each(|_| c.add(1));
        c.add(3); // beyond the total: stays at it
        let seen = seen.into_inner().unwrap();
        assert_eq!(seen.len(), 502);
        assert!(seen.iter().all(|(s, _, t)| s == "files" && *t == 500));
        let counts: Vec<u64> = seen.iter().map(|x| x.1).collect();
        assert_eq!(counts[0], 0);
        assert!(counts.windows(2).all(|w| w[1] == w[0] + 1 || w[1] == 500));
        assert_eq!(*counts.last().unwrap(), 500);
    }

    #[test]
    fn raise_to_ignores_lower_counts_and_finish_reaches_the_total() {
        let seen = Mutex::new(Vec::new());
        let obs = |_: &str, done: u64, _: u64| seen.lock().unwrap().push(done);
        let c = Counter::new(&obs, "scp", 30);
        c.raise_to(4);
        c.raise_to(2);
        c.raise_to(7);
        c.finish();
        assert_eq!(seen.into_inner().unwrap(), vec![0, 4, 7, 30]);
    }
}
