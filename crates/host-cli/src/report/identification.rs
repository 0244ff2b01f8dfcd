//! Fig. 4.2-4.7: the model identified from an excitation run, validated on the bell move.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use kraken_dynamics::models;
use kraken_identify::IdentificationResult;
use kraken_identify::validate::{ChannelError, ValidateOptions, ValidationReport, validate_logs};
use kraken_identify::{FitOptions, identify_logs};

use super::page::{Page, Section, fill};
use super::runner::{Run, Runner};

/// Fig. 4.2-4.7: identification from an excitation run, validated on the bell move:
/// measured against predicted base wrench per channel.
pub(super) fn identification(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let excitation = runner.run("identify_excitation.toml", "identify_excitation", "excitation", &[])?;
    let validation = runner.run("free_motion.toml", "identify_validation", "validation", &[])?;
    let (result, report) = identify_and_validate(&excitation, &validation)?;
    let name = "identification.png";
    crate::plot::plot(&report, &out.join(name))?;
    page.sections.push(section(&result, &report, name));
    Ok(())
}

/// The model identified from the `excitation` run's log (as `host-cli identify`), and its
/// prediction of the `validation` run's (as `host-cli validate`).
fn identify_and_validate(
    excitation: &Run,
    validation: &Run,
) -> Result<(IdentificationResult, ValidationReport)> {
    let chain = models::builtin("lab_2dof").map_err(|e| anyhow!("{e}"))?;
    let result = identify_logs(
        &chain,
        "lab_2dof",
        std::slice::from_ref(&excitation.log),
        &FitOptions::default(),
        &mut |_| {},
    )
    .context("identifying the excitation run")?;
    let report =
        validate_logs(&result, &chain, std::slice::from_ref(&validation.log), &ValidateOptions::default())
            .context("validating on the bell move")?;
    Ok((result, report))
}

/// A channel the bell move moves: one it leaves still (its spread no more than the error)
/// would compare noise with noise.
fn moving(c: &ChannelError) -> bool {
    c.spread > 2.0 * c.rms
}

/// The validation table: each channel's error against the spread of its signal.
fn table(report: &ValidationReport) -> String {
    let mut table = String::from(
        "| channel | rms error | spread of the signal | ratio | max error |\n|---|---|---|---|---|\n",
    );
    for c in &report.channels {
        let unit = if c.name.starts_with('F') { "N" } else { "N·m" };
        let ratio = if moving(c) { format!("{:.2} %", 100.0 * c.ratio) } else { "(still)".to_owned() };
        let _ = writeln!(
            table,
            "| {} | {:.4} {unit} | {:.4} {unit} | {ratio} | {:.4} {unit} |",
            c.name, c.rms, c.spread, c.max
        );
    }
    table
}

/// The page's section: the fit's numbers, its physical consistency and the validation table.
fn section(result: &IdentificationResult, report: &ValidationReport, figure: &str) -> Section {
    let physical = kraken_identify::physical::check(result);
    let moving: Vec<f64> = report.channels.iter().filter(|c| moving(c)).map(|c| 100.0 * c.ratio).collect();
    let key = format!(
        "validation error {:.1}-{:.1} % of each moving channel's spread; condition number {:.1} (columns scaled)",
        moving.iter().copied().fold(f64::INFINITY, f64::min),
        moving.iter().copied().fold(0.0, f64::max),
        result.fit.condition_number_scaled
    );
    let model = if result.channels.torques {
        "the combined model of base wrench and joint torques with friction"
    } else {
        "the base wrench"
    };
    let consistency = match physical.explanation() {
        None => "physically consistent: a physical arm has these base parameters".to_owned(),
        Some(why) => format!("not physically consistent: {why}"),
    };
    Section {
        title: "Identification (Fig. 4.2-4.7)".into(),
        figure: figure.into(),
        thesis: fill(include_str!("text/identification_thesis.md"), &[]),
        body: fill(
            include_str!("text/identification.md"),
            &[
                ("model", &model),
                ("rank", &result.fit.rank),
                ("base_parameters", &result.base_parameters.len()),
                ("condition", &format!("{:.1}", result.fit.condition_number)),
                ("condition_scaled", &format!("{:.1}", result.fit.condition_number_scaled)),
                ("consistency", &consistency),
                ("table", &table(report)),
            ],
        ),
        key,
        thesis_key:
            "Fig. 4.2-4.7 overlaid, no error figure; cable tension spoiled the fit, Table 4.2 not physical"
                .into(),
    }
}
