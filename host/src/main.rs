//! `freespace`: the command-line tool of the freespace system.
//!
//! Parses the command line, runs the subcommand (`cli/`) and turns its outcome into the exit
//! code: 0 success, 1 a check that ran and failed ([`freespace_host::CheckFailed`]), 2 an
//! error (bad input, missing file, usage; clap's usage errors exit with 2 too). An error is
//! printed once, as `error: ` and its chain of causes, outermost first.

use clap::Parser;
use std::io::Write;

mod cli;

/// A real-time floor occupancy map from several calibrated cameras.
#[derive(Parser)]
#[command(
    name = "freespace",
    version,
    about = "A real-time map of which floor space is occupied, from several calibrated cameras."
)]
struct Cli {
    #[command(subcommand)]
    command: cli::Command,
}

fn main() {
    let cli = Cli::parse();
    let code = match cli.command.run() {
        Ok(()) => 0,
        Err(e) if is_broken_pipe(&e) => 0,
        Err(e) => {
            let mut msg = String::from("error: ");
            for (i, cause) in e.chain().enumerate() {
                if i > 0 {
                    msg.push_str(": ");
                }
                msg.push_str(&cause.to_string());
            }
            let _ = writeln!(std::io::stderr(), "{msg}");
            if e.downcast_ref::<freespace_host::CheckFailed>().is_some() {
                1
            } else {
                2
            }
        }
    };
    std::process::exit(code);
}

/// Whether the error is a closed standard output (`freespace map ... | head -1`): the reader
/// has all it wanted, so the program ends quietly.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
