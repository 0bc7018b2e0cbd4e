//! The outcome of a check that ran to its end and failed, apart from errors that stopped it.

use std::fmt;

/// A check that ran and did not pass: accuracy below its target, map frames that differ, a
/// calibration whose figures miss their tolerances. The `freespace` binary exits with 1 for
/// it and with 2 for every other error (bad input, missing file, usage).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckFailed(pub String);

impl fmt::Display for CheckFailed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CheckFailed {}
