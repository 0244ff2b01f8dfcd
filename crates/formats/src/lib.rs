//! The files Kraken's programs exchange, defined once: `kraken-ctl`, `host-cli` and Python
//! read and write them through these types, so a writer and its reader cannot drift apart.
//!
//! - [`excitation`]: the excitation trajectory (`kraken-excitation/1`, TOML) that `host-cli
//!   excite` designs and `kraken-ctl` runs;
//! - [`identification`] and [`layout`]: `RESULT.json` (`kraken-identification/1`) that
//!   `host-cli identify` writes and `kraken-ctl` and Python load as a model;
//! - [`limits`]: the check of a trajectory against an arm's joint limits;
//! - [`hydro`]: the hydrodynamics sidecar (`kraken-hydro/1`, TOML) that replaces a chain's
//!   per-link water parameters by link name (`docs/hydro-format.md`);
//! - [`truth`]: the simulated arm's truth (`kraken-truth/1`, JSON) that `kraken-ctl` writes
//!   beside a simulation's log, for tools to compare with (never read by the controller);
//! - [`durable`]: how they are written (atomically, synced), and [`bounded`]: how they are
//!   read (within a size limit).
//!
//! Serde and the model only: no logs, no linear algebra, so the target binary links this
//! and not the identification crate.

pub mod bounded;
pub mod durable;
pub mod excitation;
pub mod hydro;
pub mod identification;
pub mod layout;
pub mod limits;
pub mod truth;
