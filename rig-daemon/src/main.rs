//! The `rig` binary. All logic lives in the library; this file only dispatches.

use clap::Parser;

fn main() {
    let cli = rig_daemon::cli::Cli::parse();
    if let Err(e) = rig_daemon::commands::run(cli) {
        eprintln!("rig: {e:#}");
        std::process::exit(2);
    }
}
