//! Identification of the Kraken arm's dynamics from logged runs (thesis ch. 2.3).
//!
//! The pipeline, each stage its own module:
//!
//! ```text
//!  MCAP logs --source--> aligned uniform samples (q, wrench, efforts) per segment
//!            --signal--> zero-phase low-pass, qd and qdd by differentiation (same filter on all)
//!            --rows-----> regressor rows per channel (base wrench eq. 2.17, torques eq. 2.22-2.25)
//!            --structure> base parameters: pivoted QR at random states + regrouping (eq. 2.32-2.37)
//!            --accumulate> streaming QR per channel (bounded memory, TSQR-style)
//!            --estimate--> weighted least squares, standard deviations, fit statistics
//!  RESULT.json <--result-- base parameter definitions and values, offset, friction
//! ```
//!
//! Before the logs, the excitation (`excite`, `host-cli excite`): Fourier coefficients
//! (eq. 2.27-2.29) that minimise the condition number of the same base regressor over one
//! period, within the arm's position, speed, acceleration and torque limits, starting and
//! ending at rest; written as the trajectory file `kraken-ctl` runs.
//!
//! ```text
//!  model + limits --excite--> (1+1)-ES on cond(base regressor) --> excite.toml --> kraken-ctl --> MCAP log
//! ```
//!
//! Beside them, the sensor's calibration (`calibrate`, `host-cli calibrate`): its mounting
//! rotation and bias from a few static poses, by orthogonal Procrustes on the model's
//! gravity reaction.

pub mod accumulate;
pub mod calibrate;
pub mod estimate;
pub mod excite;
mod feeder;
pub mod physical;
pub mod result;
pub mod rows;
mod rowstage;
pub mod signal;
pub mod source;
pub mod structure;
pub mod validate;
pub mod water;

pub use estimate::{FitOptions, Recording, StageTimes, identify_logs, identify_logs_timed, identify_samples};
pub use result::IdentificationResult;

/// The unknowns' layout: `kraken-formats`' (RESULT.json stores it).
pub use kraken_formats::layout;
pub use layout::{Channels, Layout};

pub use rows::{RowModel, row_model};
pub use structure::BaseStructure;

use std::path::PathBuf;

/// The chain's joint names, in its order.
pub(crate) fn joint_names(chain: &kraken_dynamics::HostChain) -> Vec<String> {
    chain.joints().iter().map(|j| j.name.as_str().to_owned()).collect()
}

/// Why an identification (or its input) failed. Nothing is written when one is returned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IdentifyError {
    /// A log could not be read.
    #[error(transparent)]
    Log(#[from] kraken_telemetry::log::LogError),
    /// A log was cut short (a crash or a copy in progress).
    #[error("{path} is truncated ({reason}); identification needs complete logs")]
    Truncated {
        /// The log.
        path: PathBuf,
        /// Why reading stopped.
        reason: String,
    },
    /// A log has no message on a needed topic.
    #[error("{path}: no messages on `{topic}`")]
    EmptyTopic {
        /// The log.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// The log's joint names do not match the model's.
    #[error(
        "{path}: joint {missing:?} of the model is not in the log's joint states (the log has {found:?})"
    )]
    JointNames {
        /// The log.
        path: PathBuf,
        /// The model's joint the log lacks.
        missing: String,
        /// The log's joint names.
        found: Vec<String>,
    },
    /// A message has a NaN or infinite value, or the wrong number of entries.
    #[error("{path}: {topic} message {index} (t = {time_s:.3} s): {reason}")]
    BadSample {
        /// The log.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Message index on the topic.
        index: usize,
        /// Its stamp (s from the log's first message).
        time_s: f64,
        /// What is wrong.
        reason: String,
    },
    /// A log of an arm on a moving base (its `/kraken/cycle` says the base turned or
    /// accelerated) given to a fit that assumes a fixed one.
    #[error(
        "{path} was recorded on a moving base ({what}); the rigid fit assumes a fixed base under its gravity. \
         Identify the rigid parameters from logs on a fixed base, and the buoyancy from this log with --water"
    )]
    MovingBase {
        /// The log.
        path: PathBuf,
        /// How far from a fixed base it went (the largest of each motion).
        what: String,
    },
    /// Too few samples for the number of unknowns.
    #[error(
        "too little data: {samples} usable samples for {unknowns} base parameters (need at least {needed})"
    )]
    TooShort {
        /// Samples after alignment and filtering.
        samples: usize,
        /// Base parameters.
        unknowns: usize,
        /// Samples needed.
        needed: usize,
    },
    /// The data do not excite every base parameter.
    #[error(
        "the logs do not excite the model enough: numerical rank {rank} of {expected} base parameters \
         (condition number {condition:.3e}); poorly excited: {poorly_excited}. Log a richer excitation: every joint moving, faster, for longer"
    )]
    NotExciting {
        /// Numerical rank of the data's regressor.
        rank: usize,
        /// Base parameters of the model.
        expected: usize,
        /// Condition number of the weighted base regressor.
        condition: f64,
        /// The base parameters worst determined.
        poorly_excited: String,
    },
    /// A tank test's link whose displaced mass is not positive: no volume or centre of
    /// buoyancy can be made from it.
    #[error(
        "link {link}: the displaced mass rho V is {rho_v:.6} kg{}, not positive: no volume or centre of buoyancy \
         follows from it. Likely causes: the dry parameters (--parameters) are not this arm's, the logs were not \
         in water, or the model gives this link no volume ([water] shapes or the sidecar's volume_m3) while the \
         data see its first moments",
        std.map(|s| format!(" (std {s:.3e}, fitted)")).unwrap_or_else(|| " (the model's)".into())
    )]
    NoVolume {
        /// The link's name.
        link: String,
        /// Its displaced mass (kg).
        rho_v: f64,
        /// Its standard deviation where fitted, `None` where the model's.
        std: Option<f64>,
    },
    /// No column of the regressor is seen by the chosen channels.
    #[error("the chosen channels see none of the parameters")]
    NothingToIdentify,
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// A result file unreadable, not for this model, or not written.
    #[error(transparent)]
    ResultFile(#[from] kraken_formats::identification::ResultFileError),
}
