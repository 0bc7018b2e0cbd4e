//! Standard output of the subcommands: every line goes through a locked stdout and a write
//! error comes back to the caller, so a closed pipe (`freespace map ... | head -1`) ends the
//! subcommand with an `io::Error` of kind `BrokenPipe`, which `main` turns into a quiet exit 0,
//! instead of `println!`'s panic. Callbacks that cannot return an error use [`line_or_exit`].
//!
//! Uses only `std`.

use std::fmt::Arguments;
use std::io::{self, Write};

/// Writes `args` and a newline to stdout: `outln!("{x}")?`.
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::cli::out::line(format_args!($($t)*))
    };
}

/// Writes `args` to stdout without a newline: `out!("{text}")?`.
macro_rules! out {
    ($($t:tt)*) => {
        $crate::cli::out::text(format_args!($($t)*))
    };
}

pub(crate) use {out, outln};

/// Writes `args` to the locked stdout.
pub fn text(args: Arguments<'_>) -> io::Result<()> {
    let mut o = io::stdout().lock();
    o.write_fmt(args)?;
    o.flush()
}

/// Writes `args` and a newline to the locked stdout.
pub fn line(args: Arguments<'_>) -> io::Result<()> {
    let mut o = io::stdout().lock();
    o.write_fmt(args)?;
    o.write_all(b"\n")?;
    o.flush()
}

/// [`line()`] for a callback that cannot return an error: when stdout is a closed pipe the
/// reader has all it wanted and the program exits quietly with 0; any other write error is
/// said once on stderr and the program exits with 2.
pub fn line_or_exit(args: Arguments<'_>) {
    exit_on_error(line(args));
}

/// [`text()`] for a callback that cannot return an error, as [`line_or_exit`].
pub fn text_or_exit(args: Arguments<'_>) {
    exit_on_error(text(args));
}

fn exit_on_error(r: io::Result<()>) {
    if let Err(e) = r {
        if e.kind() == io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        let _ = writeln!(io::stderr(), "error: cannot write to standard output: {e}");
        std::process::exit(2);
    }
}
