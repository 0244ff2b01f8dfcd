//! `kraken.Identification` (a `host-cli identify` result, or one made from arrays by
//! `kraken.identify`) and its predictions.
//!
//! Predictions run the identified model through the RNEA (the base wrench and torques of
//! the equivalent full parameter vector, plus the sensor offset, friction and rotor
//! inertia): a second formulation beside the regressor the fit used.

use crate::arrays::{Input, check_finite, input, shape_str, vec1};
use crate::dynamics::Robot;
use crate::errors::err;
use kraken_dynamics::{BaseMotion, HostChain, Vec3, models};
use kraken_identify::layout::MOTOR_PARAMS_PER_JOINT;
use kraken_identify::{FitOptions, IdentificationResult, Recording, identify_samples};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// An identification result: base parameters with their definitions and standard
/// deviations, the sensor offset, fit statistics, and the identified model's predictions.
#[pyclass(module = "kraken", frozen, name = "Identification")]
pub struct Identification {
    result: IdentificationResult,
    /// The arm with the identified parameters (and gravity of the fit).
    model: Robot,
    offset: [f64; 6],
    rotor_inertia: Vec<f64>,
    /// The sensor's pose in the base frame when the fit took the readings through one
    /// (`host-cli identify --sensor`): its predictions are then turned back into the sensor
    /// frame.
    sensor_in_base: Option<kraken_dynamics::Pose>,
}

impl Identification {
    fn new(result: IdentificationResult, chain: &HostChain, path: &Path) -> PyResult<Self> {
        let identified = result.apply_to(chain, path).map_err(|e| err(e.to_string()))?;
        let g = result.gravity;
        let model = Robot {
            chain: identified,
            base: BaseMotion::fixed(Vec3::new(g[0], g[1], g[2])),
            surface: Err(
                "an identified model carries no surface: locate with the model it was identified from".into(),
            ),
        };
        let l = result.layout;
        let offset = match &result.offset {
            Some(o) => o.values,
            None => [0.0; 6],
        };
        let rotor_inertia = (0..result.dof)
            .map(|j| {
                if l.motor {
                    result.parameters[l.motor_start() + MOTOR_PARAMS_PER_JOINT * j + 2]
                } else {
                    0.0
                }
            })
            .collect();
        let sensor_in_base = result.sensor_mounting.map(|m| m.pose());
        Ok(Self { result, model, offset, rotor_inertia, sensor_in_base })
    }
}

fn stacked(name: &str, obj: &Bound<'_, PyAny>, cols: usize, rows: Option<usize>) -> PyResult<Input> {
    let x = input(name, obj)?;
    let ok = matches!(x.shape.as_slice(), [r, c] if *c == cols && rows.is_none_or(|n| n == *r))
        || (cols == 1 && matches!(x.shape.as_slice(), [r] if rows.is_none_or(|n| n == *r)));
    if !ok {
        let want = match (rows, cols) {
            (Some(r), 1) => format!("({r},)"),
            (Some(r), c) => format!("({r}, {c})"),
            (None, c) => format!("(N, {c})"),
        };
        return Err(err(format!("{name}: expected shape {want}, got {}", shape_str(&x.shape))));
    }
    check_finite(name, &x)?;
    Ok(x)
}

#[pymethods]
impl Identification {
    /// Load a result file of `host-cli identify`. The arm is its built-in model or URDF
    /// (as recorded in the file) unless `robot` is given; it must have the identified joints.
    #[staticmethod]
    #[pyo3(signature = (path, robot = None))]
    fn load(path: PathBuf, robot: Option<PyRef<'_, Robot>>) -> PyResult<Self> {
        if !path.exists() {
            return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                "{} not found",
                path.display()
            )));
        }
        let result = IdentificationResult::load(&path).map_err(|e| err(e.to_string()))?;
        let chain = match robot {
            Some(r) => r.chain.clone(),
            None => match models::builtin(&result.model) {
                Ok(c) => c,
                Err(_) if Path::new(&result.model).exists() => {
                    HostChain::from_urdf_file(&result.model, Default::default())
                        .map_err(|e| err(format!("the result's model {}: {e}", result.model)))?
                }
                Err(_) => {
                    return Err(err(format!(
                        "the result's model {:?} is neither built in nor a file here: pass robot=",
                        result.model
                    )));
                }
            },
        };
        Self::new(result, &chain, &path)
    }

    /// The sensor reading the identified model predicts (load on the sensor, sensor frame,
    /// including the identified offset; a fit through a sensor mounting predicts in the
    /// base frame and turns it into the sensor's), shape (6,) or (N, 6).
    fn predict_base_wrench<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (offset, sensor) = (self.offset, self.sensor_in_base);
        self.model.kernel(vec![6]).run(
            py,
            [("q", q), ("qd", qd), ("qdd", qdd)],
            move |c, b, [q, qd, qdd], o| {
                let w = c.base_wrench(q, qd, qdd, b);
                let mut reading = kraken_dynamics::Wrench::from_fn(|k, _| offset[k] - w[k]);
                if let Some(pose) = &sensor {
                    reading = kraken_dynamics::wrench_to_frame(&reading, pose);
                }
                o[..6].copy_from_slice(reading.as_slice());
            },
        )
    }

    /// Joint torques the identified model predicts (rigid body, plus friction and rotor
    /// inertia when they were fitted), shape (n,) or (N, n).
    fn predict_joint_torques<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.result.dof;
        let ia = self.rotor_inertia.clone();
        self.model.kernel(vec![n]).run(
            py,
            [("q", q), ("qd", qd), ("qdd", qdd)],
            move |c, b, [q, qd, qdd], o| {
                let tau = c.rnea(q, qd, qdd, b) + c.friction_torques(qd);
                for j in 0..n {
                    o[j] = tau[j] + ia[j] * qdd[j];
                }
            },
        )
    }

    /// The base parameters: a dict of `name`, `definition` (its combination of standard
    /// parameters) lists and `value`, `std`, `relative_std_percent` arrays.
    #[getter]
    fn base_parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let b = &self.result.base_parameters;
        let d = PyDict::new(py);
        d.set_item("name", b.iter().map(|p| p.name.clone()).collect::<Vec<_>>())?;
        d.set_item("definition", b.iter().map(|p| p.definition.clone()).collect::<Vec<_>>())?;
        d.set_item("value", vec1(py, &b.iter().map(|p| p.value).collect::<Vec<_>>()))?;
        d.set_item("std", vec1(py, &b.iter().map(|p| p.std).collect::<Vec<_>>()))?;
        d.set_item(
            "relative_std_percent",
            vec1(py, &b.iter().map(|p| p.relative_std_percent).collect::<Vec<_>>()),
        )?;
        Ok(d)
    }

    /// The equivalent full parameter vector (see `parameter_names`): a-priori values where
    /// the data cannot separate a parameter; it predicts exactly as the base parameters do.
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &self.result.parameters)
    }

    /// Names of `parameters`: `m_1`, ..., `Izz_n`, then `fv_j, fc_j, Ia_j` if fitted, then
    /// `offset_Fx` .. `offset_Mz` if estimated.
    #[getter]
    fn parameter_names(&self) -> Vec<String> {
        self.result.parameter_names.clone()
    }

    /// The sensor offset of the equivalent vector, shape (6,) (zeros if not estimated).
    #[getter]
    fn offset<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, &self.offset)
    }

    /// Condition number of the weighted base regressor.
    #[getter]
    fn condition_number(&self) -> f64 {
        self.result.fit.condition_number
    }

    /// The same with unit-norm columns (unit free; what `max_condition` bounds).
    #[getter]
    fn condition_number_scaled(&self) -> f64 {
        self.result.fit.condition_number_scaled
    }

    /// The low-pass cut-off the fit used (Hz).
    #[getter]
    fn cutoff_hz(&self) -> f64 {
        self.result.filter.cutoff_hz
    }

    /// The arm with the identified parameters.
    #[getter]
    fn robot(&self) -> Robot {
        self.model.clone()
    }

    /// Write the result as `host-cli identify` does (JSON).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.result.save(&path).map_err(|e| err(e.to_string()))
    }

    /// The result as JSON text.
    fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.result).unwrap_or_default()
    }
}

/// Identify `robot` from arrays: times `t` (N,), positions `q` (N, n), sensor readings
/// `wrench` (N, 6; load on the sensor, sensor frame) and optionally joint torques `effort`
/// (N, n). The same pipeline as `host-cli identify` from the resampling on.
#[pyfunction]
#[pyo3(signature = (robot, t, q, wrench, effort = None, *, cutoff_hz = None, offset = true, max_condition = 1e5, model = "python", coulomb_band = kraken_identify::estimate::DEFAULT_COULOMB_BAND_RAD_S))]
#[allow(clippy::too_many_arguments)]
fn identify(
    py: Python<'_>,
    robot: PyRef<'_, Robot>,
    t: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    wrench: &Bound<'_, PyAny>,
    effort: Option<&Bound<'_, PyAny>>,
    cutoff_hz: Option<f64>,
    offset: bool,
    max_condition: f64,
    model: &str,
    coulomb_band: f64,
) -> PyResult<Identification> {
    let n = robot.chain.dof();
    let t = stacked("t", t, 1, None)?;
    let len = t.shape[0];
    let q = stacked("q", q, n, Some(len))?;
    let w = stacked("wrench", wrench, 6, Some(len))?;
    let e = effort.map(|e| stacked("effort", e, n, Some(len))).transpose()?;
    let rows = |x: &Input, c: usize| x.data.chunks(c).map(<[f64]>::to_vec).collect::<Vec<_>>();
    let rec = Recording {
        t: t.data.clone(),
        q: rows(&q, n),
        wrench: w.data.chunks(6).map(|c| core::array::from_fn(|k| c[k])).collect(),
        effort: e.as_ref().map(|e| rows(e, n)).unwrap_or_default(),
    };
    let g = robot.base.gravity;
    let options = FitOptions {
        cutoff_hz,
        use_efforts: Some(e.is_some()),
        offset,
        max_condition,
        gravity: [g.x, g.y, g.z],
        coulomb_band_rad_s: coulomb_band,
        ..FitOptions::default()
    };
    let chain = robot.chain.clone();
    let result = py
        .detach(|| identify_samples(&chain, model, &rec, &options))
        .map_err(|e| err(format!("identification failed: {e}")))?;
    Identification::new(result, &chain, Path::new(model))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Identification>()?;
    m.add_function(wrap_pyfunction!(identify, m)?)?;
    Ok(())
}
