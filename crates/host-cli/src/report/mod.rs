//! `host-cli report`: the thesis' experiments re-run on the simulated lab arm, as a page.
//!
//! The page (`docs/report/README.md`) shows the thesis' experiments, and what goes beyond
//! them, as figures and tables. Each experiment is a `kraken-ctl` configuration in
//! `examples/report/` (a user runs one alone and opens its log in Foxglove); the report runs
//! them with `kraken-ctl --as-fast-as-possible`, with the variations of a figure written as
//! overrides of the example's keys (each run's configuration is kept beside its log), reads
//! the logs with the project's reader, and draws and tabulates them. It is a `host-cli`
//! subcommand, not a Python module, because it needs no more than the crates that already
//! read logs and draw (`kraken-telemetry`, `plotters`) and then runs wherever `host-cli` runs.
//!
//! # For a reader
//! This file holds the subcommand's arguments and [`run`], which runs the experiments in
//! the page's order; [`runner`] runs one configuration through kraken-ctl and reads its log
//! back. Each experiment has its own module, in the page's order: [`identification`],
//! [`pd_tracking`], [`joint_admittance`], [`obstacle`], [`impedance`], [`filter_study`].
//! What they share: [`analysis`] (statistics, windows, step metrics, a fit), [`contact`]
//! (the tool's geometry and the plane obstacle), [`config`] (what a run's configuration
//! says) and [`page`] (the page, its sections and its text). Dependencies point one way:
//! from this file to the experiments, from them to what they share.
//!
//! # For a writer
//! The page's prose is in `text/*.md`, one paragraph a line, read with `include_str!` and
//! filled by [`page::fill`] (`{name}` placeholders); the tables and numbers are in the code.

mod analysis;
mod config;
mod contact;
mod filter_study;
mod identification;
mod impedance;
mod joint_admittance;
mod obstacle;
mod page;
mod pd_tracking;
mod runner;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};

use page::Page;
use runner::Runner;

/// `host-cli report`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Where the page and its figures go.
    #[arg(long, default_value = "docs/report")]
    out: PathBuf,
    /// The experiments' kraken-ctl configurations.
    #[arg(long, default_value = "examples/report")]
    scenarios: PathBuf,
    /// The kraken-ctl to run (default: the one beside this host-cli, else on PATH).
    #[arg(long, value_name = "PATH")]
    kraken_ctl: Option<PathBuf>,
    /// Where the runs' configurations and logs go (default: a temporary directory,
    /// removed at the end).
    #[arg(long, value_name = "DIR")]
    logs: Option<PathBuf>,
    /// Short versions: the first variation of each figure only (for tests).
    #[arg(long)]
    quick: bool,
}

pub(crate) fn run(args: &Args) -> Result<ExitCode> {
    let temp;
    let logs = match &args.logs {
        Some(dir) => dir.clone(),
        None => {
            temp = tempfile::tempdir().context("creating a directory for the logs")?;
            temp.path().to_owned()
        }
    };
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut runner =
        Runner::new(kraken_ctl(args.kraken_ctl.as_deref())?, args.scenarios.clone(), logs, args.quick);
    let mut page = Page::default();
    identification::identification(&mut runner, &args.out, &mut page)?;
    pd_tracking::pd_tracking(&mut runner, &args.out, &mut page)?;
    joint_admittance::joint_admittance(&mut runner, &args.out, &mut page)?;
    obstacle::obstacle(&mut runner, &args.out, &mut page)?;
    impedance::impedance(&mut runner, &args.out, &mut page)?;
    filter_study::filter_study(&mut runner, &args.out, &mut page)?;
    let readme = args.out.join("README.md");
    std::fs::write(&readme, page.markdown(args.quick))
        .with_context(|| format!("cannot write {}", readme.display()))?;
    outln!(
        "{} runs of kraken-ctl; {} figures and {} in {}",
        runner.runs,
        page.sections.len(),
        readme.display(),
        args.out.display()
    )?;
    Ok(ExitCode::SUCCESS)
}

/// The kraken-ctl binary: `given`, else the one beside this executable, else `kraken-ctl`
/// on PATH.
fn kraken_ctl(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_owned());
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join("kraken-ctl")))
        .filter(|p| p.is_file());
    Ok(beside.unwrap_or_else(|| PathBuf::from("kraken-ctl")))
}
