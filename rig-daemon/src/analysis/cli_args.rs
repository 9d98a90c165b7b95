//! `rig analyze LOG.mcap [--step N] [--json OUT] [--plot DIR] [--quiet]`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::{analyze_path, plots, table, AnalyzeOptions};

/// `rig analyze` options.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The MCAP log (from `rig run` or `rig sim`).
    pub log: PathBuf,
    /// Analyse only this step of the plan.
    #[arg(long)]
    pub step: Option<usize>,
    /// Write the analysis as JSON here (schema: docs/analysis-json.md).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write SVG plots into this directory.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// No table (JSON and plots are still written).
    #[arg(long)]
    pub quiet: bool,
}

/// Run `rig analyze`.
pub fn run_cli(a: &AnalyzeArgs) -> anyhow::Result<()> {
    let opts = AnalyzeOptions { step: a.step, keep_traces: a.plot.is_some() };
    let started = std::time::Instant::now();
    let rep = analyze_path(&a.log, &opts)?;
    let wall = started.elapsed().as_secs_f64();
    if !a.quiet {
        print!("{}", table::report_table(&rep));
        println!("\n{} records analysed in {wall:.2} s", rep.records);
    }
    if let Some(path) = &a.json {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let text = serde_json::to_string_pretty(&rep)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        if !a.quiet {
            println!("JSON: {}", path.display());
        }
    }
    if let Some(dir) = &a.plot {
        let files = plots::write_plots(&rep, dir)?;
        if !a.quiet {
            println!("plots: {} files in {}", files.len(), dir.display());
        }
    }
    Ok(())
}
