//! `freespace export-firmware`, `check-frames` and `budget`: the host side of the firmware.

pub use freespace_host::firmware::budget::BudgetArgs;
pub use freespace_host::firmware::export::{CheckArgs, ExportArgs};

/// Writes the firmware's data.
pub fn run_export(a: ExportArgs) -> anyhow::Result<()> {
    freespace_host::firmware::export::run_export(&a)
}

/// Compares the device's map frames with the host's.
pub fn run_check(a: CheckArgs) -> anyhow::Result<()> {
    freespace_host::firmware::export::run_check(&a)
}

/// Prints the firmware's budget.
pub fn run_budget(a: BudgetArgs) -> anyhow::Result<()> {
    freespace_host::firmware::budget::run(&a)
}
