//! The prediction side of `RESULT.json` (whose format lives in `kraken-formats`):
//! [`Predictor`], the fitted channels at given states through the fit's own rows.

use std::path::Path;

use kraken_dynamics::{BaseMotion, HostChain};

pub use kraken_formats::identification::*;

use crate::IdentifyError;
use crate::layout::{Channels, Layout};
use crate::rows::{RowModel, row_model};

/// Predicts the sensor reading (with the offset) and the joint torques at given states.
pub struct Predictor {
    model: Box<dyn RowModel>,
    layout: Layout,
    theta: Vec<f64>,
    rows: Vec<f64>,
}

impl std::fmt::Debug for Predictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Predictor").field("layout", &self.layout).finish()
    }
}

impl Predictor {
    /// A predictor of the fitted channels for `chain` (which must be the identified arm).
    ///
    /// # Errors
    /// As [`IdentificationResult::check_model`].
    pub fn new(result: &IdentificationResult, chain: &HostChain, path: &Path) -> Result<Self, IdentifyError> {
        result.check_model(chain, path)?;
        let g = result.gravity;
        let chain = with_coulomb_band(chain, result.coulomb_band_rad_s);
        let model = row_model(&chain, BaseMotion::fixed(kraken_dynamics::Vec3::new(g[0], g[1], g[2])));
        Ok(Predictor { model, layout: result.layout, theta: result.parameters.clone(), rows: Vec::new() })
    }

    /// The predicted channels `channels` at one state, into `out` (wrench first).
    pub fn predict(&mut self, channels: Channels, q: &[f64], qd: &[f64], qdd: &[f64], out: &mut [f64]) {
        let cols = self.layout.len();
        let count = channels.count(self.model.dof());
        self.rows.resize(count * cols, 0.0);
        self.model.rows(&self.layout, channels, q, qd, qdd, &mut self.rows);
        for (c, o) in out.iter_mut().enumerate().take(count) {
            *o = self.rows[c * cols..(c + 1) * cols].iter().zip(&self.theta).map(|(a, b)| a * b).sum();
        }
    }
}
