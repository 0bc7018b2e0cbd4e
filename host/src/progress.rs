//! Progress of long steps, reported to whoever runs them: the CLI draws a bar, tests and
//! library callers pass `<dyn Progress>::none()`.

/// A progress callback: `set_length(n)` announces the number of steps (once known), `advance(n)`
/// reports `n` more steps done. Cheap to call from the step loop; must not block.
pub trait Progress: Sync {
    /// The number of steps of the current task (replaces an earlier length).
    fn set_length(&self, len: u64);
    /// `n` more steps are done.
    fn advance(&self, n: u64);
}

/// Progress that nobody watches.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn set_length(&self, _len: u64) {}
    fn advance(&self, _n: u64) {}
}

impl dyn Progress {
    /// Progress that nobody watches, as a trait object.
    pub fn none() -> &'static dyn Progress {
        &NoProgress
    }
}
