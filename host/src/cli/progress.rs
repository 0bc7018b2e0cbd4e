//! Progress bars on the terminal, for the library's [`freespace_host::Progress`] callbacks.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps labelled `msg` (`len` 0: the length comes later from the task).
pub fn bar(len: u64, msg: &str) -> Bar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    Bar(pb)
}

/// An indicatif bar that the library reports to.
pub struct Bar(pub ProgressBar);

impl freespace_host::Progress for Bar {
    fn set_length(&self, len: u64) {
        self.0.set_length(len);
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn set_message(&self, msg: &str) {
        self.0.reset();
        self.0.set_message(msg.to_string());
    }
}

impl std::ops::Deref for Bar {
    type Target = ProgressBar;
    fn deref(&self) -> &ProgressBar {
        &self.0
    }
}
