//! Timing a piece of work on a shared machine: medians of batches, and interleaved rounds for
//! figures compared in one ratio.
//!
//! May use std only.

use std::time::{Duration, Instant};

/// Times `f` repeatedly for at least `budget`; returns seconds per call (the median of
/// several batches, to shed the noise of a shared machine).
pub fn time_per_call(budget: Duration, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    f();
    let once = t.elapsed().as_secs_f64().max(1e-7);
    let batch = ((budget.as_secs_f64() / 7.0 / once) as usize).max(1);
    let mut samples: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            t.elapsed().as_secs_f64() / batch as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// Times each of `jobs` for about `budget` in all, interleaved: nine rounds, each timing a
/// batch of every job in turn. Returns seconds per call of each job (median over rounds).
pub fn time_interleaved(budget: Duration, jobs: &mut [Box<dyn FnMut() + '_>]) -> Vec<f64> {
    let per = budget.as_secs_f64() / jobs.len().max(1) as f64 / 9.0;
    let batch: Vec<usize> = jobs
        .iter_mut()
        .map(|f| {
            f();
            let t = Instant::now();
            f();
            ((per / t.elapsed().as_secs_f64().max(1e-7)) as usize).max(1)
        })
        .collect();
    let mut samples = vec![Vec::new(); jobs.len()];
    for _ in 0..9 {
        for ((f, &b), s) in jobs.iter_mut().zip(&batch).zip(samples.iter_mut()) {
            let t = Instant::now();
            for _ in 0..b {
                f();
            }
            s.push(t.elapsed().as_secs_f64() / b as f64);
        }
    }
    samples
        .into_iter()
        .map(|mut s| {
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        })
        .collect()
}
