//! What the experiments read back from a run's configuration: its steps, its push, numbers.

use anyhow::{Result, anyhow};
use kraken_dynamics::Vec3;

/// A step of `[[scenario.steps]]` with the key `action`: its `at_s` and the step.
pub(super) fn step<'a>(config: &'a toml::Table, action: &str) -> Option<(f64, &'a toml::Table)> {
    let steps = config.get("scenario")?.get("steps")?.as_array()?;
    steps
        .iter()
        .filter_map(|s| s.as_table())
        .find(|s| s.contains_key(action))
        .map(|s| (s.get("at_s").and_then(num).unwrap_or(0.0), s))
}

/// A float or an integer, as a float.
pub(super) fn num(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// An array of three numbers.
pub(super) fn vec3(v: Option<&toml::Value>) -> Option<Vec3> {
    let a = v?.as_array()?;
    match a.as_slice() {
        [x, y, z] => Some(Vec3::new(num(x)?, num(y)?, num(z)?)),
        _ => None,
    }
}

/// The push of a run: start (s after the mode started), hold (s), force (base frame, N).
pub(super) fn push_of(config: &toml::Table) -> Result<(f64, f64, Vec3)> {
    let (t_start, _) = step(config, "start").ok_or_else(|| anyhow!("the scenario starts no mode"))?;
    let (t_push, s) = step(config, "push_n").ok_or_else(|| anyhow!("the scenario has no push"))?;
    let hold = s.get("hold_s").and_then(num).ok_or_else(|| anyhow!("the push has no hold_s"))?;
    let f = vec3(s.get("push_n")).ok_or_else(|| anyhow!("push_n is not 3 numbers"))?;
    Ok((t_push - t_start, hold, f))
}
