//! `kraken.Robot`: the rigid-body model and its algorithms, one state or many.
//!
//! Every method takes joint vectors of shape `(n,)` for one state or `(N, n)` for `N`
//! states and returns the result of one state, or the `N` results stacked along a first
//! axis. Inputs are checked (shape, finiteness) and copied while holding the GIL; the
//! computation runs with the GIL released, split over the machine's cores for large batches.

use crate::arrays::{Input, check_finite, input, output, shape_str, vec1, vector};
use crate::errors::err;
use kraken_control::contact::{Contact, ContactLocator, LocatorConfig};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::urdf::{UrdfError, UrdfOptions, geometry_from_urdf_str};
use kraken_dynamics::{
    BaseMotion, GRAVITY_EARTH, HYDRO_PARAMS_PER_LINK, HostChain, JointVector, MAX_DOF, PARAMS_PER_LINK, Vec3,
    models,
};
use kraken_dynamics::{ModelSource, SourceError};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use std::path::PathBuf;

type V = JointVector<MAX_DOF>;
/// Columns of the host chain's regressors.
const P: usize = PARAMS_PER_LINK * MAX_DOF;
const H: usize = HYDRO_PARAMS_PER_LINK * MAX_DOF;
/// Batches smaller than this run on the calling thread.
const PARALLEL_MIN_STATES: usize = 2048;

/// A serial arm: joints, links and tool, from a URDF file or a built-in model.
///
/// Frames and units follow docs/ARCHITECTURE.md: base frame = the F/T sensor frame,
/// wrenches `[Fx, Fy, Fz, Mx, My, Mz]` (N, N·m) about the frame origin, Jacobian rows
/// `[v; w]` in the base frame, SI units.
#[pyclass(module = "kraken", frozen, name = "Robot")]
#[derive(Clone)]
pub struct Robot {
    pub(crate) chain: HostChain,
    pub(crate) base: BaseMotion,
    /// The surface for `locate_contact`, or why there is none.
    pub(crate) surface: Result<Geometry, String>,
}

fn urdf_error(path: &str, e: UrdfError) -> PyErr {
    match e {
        UrdfError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            pyo3::exceptions::PyFileNotFoundError::new_err(format!("URDF file {path} not found"))
        }
        UrdfError::Io { source, .. } => pyo3::exceptions::PyOSError::new_err(format!("{path}: {source}")),
        e => err(format!("bad URDF {path}: {e}")),
    }
}

/// How one method reads its inputs and what one state's result is.
pub(crate) struct Kernel<'a> {
    robot: &'a Robot,
    /// Output shape of one state.
    out_shape: Vec<usize>,
}

impl Kernel<'_> {
    /// Check `args` (all `(n,)` or all `(N, n)`), then evaluate `f` for every state with the
    /// GIL released. `f(chain, base, inputs, out)` writes one state's row-major result.
    pub(crate) fn run<'py, const K: usize>(
        &self,
        py: Python<'py>,
        args: [(&str, &Bound<'py, PyAny>); K],
        f: impl Fn(&HostChain, &BaseMotion, [&V; K], &mut [f64]) + Sync,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.robot.chain.dof();
        let mut inputs: Vec<Input> = Vec::with_capacity(K);
        for (name, obj) in args {
            let x = input(name, obj)?;
            let ok = matches!(x.shape.as_slice(), [d] if *d == n)
                || matches!(x.shape.as_slice(), [_, d] if *d == n);
            if !ok {
                return Err(err(format!(
                    "{name}: expected shape ({n},) or (N, {n}) for this {n}-joint robot, got {}",
                    shape_str(&x.shape)
                )));
            }
            if let Some(first) = inputs.first()
                && first.shape != x.shape
            {
                return Err(err(format!(
                    "{name} has shape {} but {} has shape {}: all inputs must have the same shape",
                    shape_str(&x.shape),
                    args[0].0,
                    shape_str(&first.shape)
                )));
            }
            check_finite(name, &x)?;
            inputs.push(x);
        }
        let stacked = inputs[0].shape.len() == 2;
        let count = if stacked { inputs[0].shape[0] } else { 1 };
        let out_len: usize = self.out_shape.iter().product();
        let chain = &self.robot.chain;
        let base = &self.robot.base;
        let data: Vec<&[f64]> = inputs.iter().map(|x| x.data.as_slice()).collect();
        let out = py.detach(|| {
            let mut out = vec![0.0; count * out_len];
            let eval = |first: usize, chunk: &mut [f64]| {
                for (k, o) in chunk.chunks_exact_mut(out_len.max(1)).enumerate() {
                    let s = first + k;
                    let vs: [V; K] = core::array::from_fn(|a| {
                        let mut v = V::zeros();
                        v.as_mut_slice()[..n].copy_from_slice(&data[a][s * n..(s + 1) * n]);
                        v
                    });
                    f(chain, base, core::array::from_fn(|a| &vs[a]), o);
                }
            };
            let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
            if count < PARALLEL_MIN_STATES || threads < 2 || out_len == 0 {
                eval(0, &mut out);
            } else {
                let per = count.div_ceil(threads);
                std::thread::scope(|scope| {
                    for (i, chunk) in out.chunks_mut(per * out_len).enumerate() {
                        let eval = &eval;
                        scope.spawn(move || eval(i * per, chunk));
                    }
                });
            }
            out
        });
        let mut shape = Vec::with_capacity(self.out_shape.len() + 1);
        if stacked {
            shape.push(count);
        }
        shape.extend_from_slice(&self.out_shape);
        output(py, shape, out)
    }
}

/// Write the top-left `rows x cols` block of `m` row-major into `out`.
fn write_block<const R: usize, const C: usize>(
    m: &nalgebra::SMatrix<f64, R, C>,
    rows: usize,
    cols: usize,
    out: &mut [f64],
) {
    for r in 0..rows {
        for c in 0..cols {
            out[r * cols + c] = m[(r, c)];
        }
    }
}

#[pymethods]
impl Robot {
    /// A robot from a URDF file; `tip_link` names the tool link (default: the chain's leaf link (a flange, `tool0`: fixed links included) when it is unique, else the last moving link).
    #[staticmethod]
    #[pyo3(signature = (path, *, tip_link = None))]
    fn from_urdf(path: PathBuf, tip_link: Option<String>) -> PyResult<Self> {
        let options = UrdfOptions { tip_link: tip_link.as_deref() };
        Self::load(ModelSource::Urdf { path: &path, options })
    }

    /// A robot from URDF text.
    #[staticmethod]
    #[pyo3(signature = (xml, *, tip_link = None))]
    fn from_urdf_string(xml: &str, tip_link: Option<String>) -> PyResult<Self> {
        let options = UrdfOptions { tip_link: tip_link.as_deref() };
        let chain = HostChain::from_urdf_str(xml, options).map_err(|e| urdf_error("<string>", e))?;
        let surface = geometry_from_urdf_str(xml, options);
        Ok(Self::checked(chain)?.with_surface(surface.map(|g| g.geometry).map_err(|e| e.to_string())))
    }

    /// A built-in model: "lab_2dof" (the thesis' lab arm) or "kraken_7dof".
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Self::load(ModelSource::Builtin(name))
    }

    /// Names of the built-in models.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        models::BUILTIN_MODELS.to_vec()
    }

    /// The same robot under another gravity (base frame, m/s²; default (0, 0, -9.80665)).
    fn with_gravity(&self, gravity: &Bound<'_, PyAny>) -> PyResult<Self> {
        let g = vector("gravity", gravity, 3)?;
        Ok(Self {
            chain: self.chain.clone(),
            base: BaseMotion::fixed(Vec3::new(g[0], g[1], g[2])),
            surface: self.surface.clone(),
        })
    }

    /// Gravity the dynamics assume (base frame, m/s²), shape (3,).
    #[getter]
    fn gravity_vector<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        vec1(py, self.base.gravity.as_slice())
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Joint names, base first.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joints().iter().map(|j| j.name.to_string()).collect()
    }

    /// Link names, base first (link i is moved by joint i).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.chain.links().iter().map(|l| l.name.to_string()).collect()
    }

    /// Total mass of the links (kg).
    #[getter]
    fn total_mass(&self) -> f64 {
        self.chain.total_mass()
    }

    /// Lower and upper joint limits, each shape (n,).
    fn position_limits<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, numpy::PyArray1<f64>>, Bound<'py, numpy::PyArray1<f64>>) {
        let (lo, hi) = self.chain.position_limits();
        let n = self.chain.dof();
        (vec1(py, &lo.as_slice()[..n]), vec1(py, &hi.as_slice()[..n]))
    }

    /// The standard parameters, shape (10 n,): per link `[m, m cx, m cy, m cz, Ixx, Ixy,
    /// Ixz, Iyy, Iyz, Izz]`, link frame, inertia about the link origin.
    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        let mut phi = vec![0.0; PARAMS_PER_LINK * self.chain.dof()];
        self.chain.write_parameters(&mut phi);
        numpy::PyArray1::from_vec(py, phi)
    }

    /// The model as URDF text (for Pinocchio, MuJoCo, viewers): same joints, dynamics and
    /// tool pose; URDF link frames sit at the joints.
    #[pyo3(signature = (robot_name = "kraken"))]
    fn to_urdf(&self, robot_name: &str) -> String {
        self.chain.to_urdf(robot_name)
    }

    /// Joint torques of the RNEA (N·m), shape (n,) or (N, n).
    fn rnea<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        self.kernel(vec![n]).run(py, [("q", q), ("qd", qd), ("qdd", qdd)], |c, b, [q, qd, qdd], o| {
            o.copy_from_slice(&c.rnea(q, qd, qdd, b).as_slice()[..n]);
        })
    }

    /// The wrench the base exerts on the arm, base frame about its origin,
    /// `[Fx, Fy, Fz, Mx, My, Mz]`: shape (6,) or (N, 6). At rest `+m g` upward.
    fn base_wrench<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.kernel(vec![6]).run(py, [("q", q), ("qd", qd), ("qdd", qdd)], |c, b, [q, qd, qdd], o| {
            o.copy_from_slice(c.base_wrench(q, qd, qdd, b).as_slice());
        })
    }

    /// Joint-torque regressor `Y` with `rnea == Y @ parameters()`: shape (n, 10 n) or (N, n, 10 n).
    fn regressor<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        let p = PARAMS_PER_LINK * n;
        self.kernel(vec![n, p]).run(py, [("q", q), ("qd", qd), ("qdd", qdd)], |c, b, [q, qd, qdd], o| {
            write_block(&c.joint_regressor::<P>(q, qd, qdd, b), n, p, o);
        })
    }

    /// Base-wrench regressor `Y_b` with `base_wrench == Y_b @ parameters()`: shape
    /// (6, 10 n) or (N, 6, 10 n).
    fn base_regressor<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let p = PARAMS_PER_LINK * self.chain.dof();
        self.kernel(vec![6, p]).run(py, [("q", q), ("qd", qd), ("qdd", qdd)], |c, b, [q, qd, qdd], o| {
            write_block(&c.base_regressor::<P>(q, qd, qdd, b), 6, p, o);
        })
    }

    /// The same robot in water of `density` (kg/m³; 1000 fresh, 1025 sea): each link's
    /// buoyancy, added mass and drag from its surface (strip theory, docs/underwater.md),
    /// then the entries of the `kraken-hydro/1` sidecar file `hydro`. Every dynamics method
    /// of the result includes them (`rnea`, `base_wrench`, `mass_matrix`, ...).
    #[pyo3(signature = (density, hydro=None))]
    fn submerged(&self, density: f64, hydro: Option<PathBuf>) -> PyResult<Self> {
        let mut chain = self.chain.clone();
        let water = kraken_dynamics::Water { density };
        match &self.surface {
            Ok(g) => chain.submerge(water, g),
            Err(_) => chain.set_water(Some(water)),
        }
        .map_err(|e| err(format!("density {density}: {e}")))?;
        if let Some(path) = &hydro {
            let file = kraken_formats::hydro::HydroFile::load(path).map_err(|e| err(e.to_string()))?;
            file.apply(&mut chain).map_err(|e| err(format!("{}: {e}", path.display())))?;
        }
        Ok(Self { chain, base: self.base, surface: self.surface.clone() })
    }

    /// The water's density (kg/m³), `None` in air.
    #[getter]
    fn water_density(&self) -> Option<f64> {
        self.chain.water().map(|w| w.density)
    }

    /// The water parameters per link `[rho V, rho V c_b (3), the added mass's upper
    /// triangle (21)]` (kg, kg·m, ...): shape (25 n,); zero in air.
    fn hydro_parameters<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        let psi = self.chain.hydro_parameters::<H>();
        vec1(py, &psi.as_slice()[..HYDRO_PARAMS_PER_LINK * self.chain.dof()])
    }

    /// Water regressor of the base wrench: in water, `base_wrench` less the same robot's in
    /// air is `hydro_base_regressor @ hydro_parameters()` plus the drag (not linear in any
    /// parameter): shape (6, 25 n) or (N, 6, 25 n).
    fn hydro_base_regressor<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let p = HYDRO_PARAMS_PER_LINK * self.chain.dof();
        self.kernel(vec![6, p]).run(py, [("q", q), ("qd", qd), ("qdd", qdd)], |c, b, [q, qd, qdd], o| {
            write_block(&c.hydro_base_regressor::<H>(q, qd, qdd, b), 6, p, o);
        })
    }

    /// Joint-space mass matrix `M(q)` (CRBA): shape (n, n) or (N, n, n).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        self.kernel(vec![n, n]).run(py, [("q", q)], |c, _, [q], o| write_block(&c.mass_matrix(q), n, n, o))
    }

    /// Gravity torques `g(q)` (N·m) under the robot's gravity: shape (n,) or (N, n).
    fn gravity<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        self.kernel(vec![n]).run(py, [("q", q)], |c, b, [q], o| {
            o.copy_from_slice(&c.gravity_torques(q, &b.gravity).as_slice()[..n]);
        })
    }

    /// Pose of the tool frame in the base frame, a 4x4 homogeneous transform: shape (4, 4)
    /// or (N, 4, 4).
    fn forward_kinematics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.kernel(vec![4, 4]).run(py, [("q", q)], |c, _, [q], o| {
            write_block(&c.tool_pose(q).to_homogeneous(), 4, 4, o);
        })
    }

    /// Pose of every link frame in the base frame, 4x4 homogeneous transforms in joint
    /// order: shape (n, 4, 4) or (N, n, 4, 4).
    fn link_poses<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        self.kernel(vec![n, 4, 4]).run(py, [("q", q)], |c, _, [q], o| {
            for (pose, block) in c.link_poses(q).iter().take(n).zip(o.chunks_exact_mut(16)) {
                write_block(&pose.to_homogeneous(), 4, 4, block);
            }
        })
    }

    /// Where a single point contact with a pure force touches the arm, from the external
    /// wrench on the arm (base frame about its origin, `[F; M]`, shape (6,) or (N, 6)) at
    /// joint positions `q` ((n,) or (N, n)), and the external joint torques `tau_ext` when
    /// known (same shape as `q`). The surface is the built-in model's or the URDF's
    /// `<collision>` elements (meshes by their bounding capsule).
    ///
    /// Returns a dict of arrays, one entry per state (stacked along a first axis for N
    /// states): `state` (0 located, 1 no force, 2 not a point force, 3 the line misses the
    /// arm), `located` (bool), `link` (the 0-based link, -1 when not located), `point`
    /// (on the line of action: where it enters the surface, or for a near miss its point
    /// nearest the surface), `normal` (outward) and `force` (base frame, (3,) each),
    /// `line_moment` (N·m), `miss` (m, the point's distance from the surface, 0 when the
    /// line enters it; the surface point is `point - miss * normal`), `torque_residual`
    /// (N·m, NaN without torques), `next_candidate` (m),
    /// `candidates`, `ambiguous` (bool). Thresholds: `min_force` (N), `max_miss` (m).
    #[pyo3(signature = (q, wrench, tau_ext = None, *, min_force = LocatorConfig::DEFAULT.min_force_n, max_miss = LocatorConfig::DEFAULT.max_miss_m))]
    fn locate_contact<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        wrench: &Bound<'py, PyAny>,
        tau_ext: Option<&Bound<'py, PyAny>>,
        min_force: f64,
        max_miss: f64,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let geometry =
            self.surface.as_ref().map_err(|why| err(format!("no surface to locate contacts on: {why}")))?;
        if !(min_force.is_finite() && min_force > 0.0 && max_miss.is_finite() && max_miss >= 0.0) {
            return Err(err("min_force must be positive and max_miss not negative"));
        }
        let config = LocatorConfig { min_force_n: min_force, max_miss_m: max_miss, ..LocatorConfig::DEFAULT };
        let locator = ContactLocator::new(*geometry, config);
        let n = self.chain.dof();
        let q = input("q", q)?;
        let stacked = q.shape.len() == 2;
        let count = if stacked { q.shape[0] } else { 1 };
        let want = |name: &str, width: usize, x: &crate::arrays::Input| -> PyResult<()> {
            let ok = if stacked { x.shape == [count, width] } else { x.shape == [width] };
            if ok {
                check_finite(name, x)
            } else {
                let expect = if stacked { format!("({count}, {width})") } else { format!("({width},)") };
                Err(err(format!(
                    "{name}: expected shape {expect} for this {n}-joint robot, got {}",
                    shape_str(&x.shape)
                )))
            }
        };
        if !matches!(q.shape.as_slice(), [d] | [_, d] if *d == n) {
            return Err(err(format!("q: expected shape ({n},) or (N, {n}), got {}", shape_str(&q.shape))));
        }
        want("q", n, &q)?;
        let w = input("wrench", wrench)?;
        want("wrench", 6, &w)?;
        let tau = tau_ext.map(|t| input("tau_ext", t)).transpose()?;
        if let Some(t) = &tau {
            want("tau_ext", n, t)?;
        }
        let chain = &self.chain;
        let found: Vec<Contact> = py.detach(|| {
            (0..count)
                .map(|s| {
                    let mut qs = V::zeros();
                    qs.as_mut_slice()[..n].copy_from_slice(&q.data[s * n..(s + 1) * n]);
                    let ws = kraken_dynamics::Wrench::from_column_slice(&w.data[s * 6..(s + 1) * 6]);
                    let ts = tau.as_ref().map(|t| {
                        let mut v = V::zeros();
                        v.as_mut_slice()[..n].copy_from_slice(&t.data[s * n..(s + 1) * n]);
                        v
                    });
                    locator.locate(chain, &qs, &ws, ts.as_ref())
                })
                .collect()
        });
        contacts_dict(py, &found, stacked)
    }

    /// Geometric Jacobian of the tool origin, rows `[v; w]` in the base frame: shape
    /// (6, n) or (N, 6, n).
    fn jacobian<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.chain.dof();
        self.kernel(vec![6, n]).run(py, [("q", q)], |c, _, [q], o| write_block(&c.tool_jacobian(q), 6, n, o))
    }

    fn __repr__(&self) -> String {
        format!("Robot(dof={}, joints={:?})", self.chain.dof(), self.joint_names())
    }
}

impl Robot {
    pub(crate) fn checked(chain: HostChain) -> PyResult<Self> {
        if chain.dof() == 0 {
            return Err(err("the model has no moving joints"));
        }
        Ok(Self {
            chain,
            base: BaseMotion::fixed(Vec3::new(0.0, 0.0, -GRAVITY_EARTH)),
            surface: Err("the model has no surface".into()),
        })
    }

    /// The same robot with `surface` for `locate_contact` (checked against its links).
    /// The robot of `source`, with its surface when it has a usable one.
    fn load(source: ModelSource<'_>) -> PyResult<Self> {
        let shown = source.name();
        let chain = source.chain().map_err(|e| match e {
            SourceError::Urdf(e) => urdf_error(&shown, e),
            e => err(format!("{shown:?}: {e}")),
        })?;
        let surface = source.surface().map(|u| u.geometry).map_err(|e| e.to_string());
        Ok(Self::checked(chain)?.with_surface(surface))
    }

    pub(crate) fn with_surface(mut self, surface: Result<Geometry, String>) -> Self {
        self.surface = surface.and_then(|g| {
            g.check(self.chain.dof()).map_err(|e| e.to_string())?;
            if g.is_empty() { Err("the URDF has no <collision> on the arm's links".into()) } else { Ok(g) }
        });
        self
    }

    pub(crate) fn kernel(&self, out_shape: Vec<usize>) -> Kernel<'_> {
        Kernel { robot: self, out_shape }
    }
}

/// `locate_contact`'s answer as a dict of numpy arrays.
fn contacts_dict<'py>(
    py: Python<'py>,
    found: &[Contact],
    stacked: bool,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use pyo3::types::PyDictMethods;
    let lead = |width: Option<usize>| {
        let mut shape = if stacked { vec![found.len()] } else { vec![] };
        shape.extend(width);
        shape
    };
    let scalar = |f: &dyn Fn(&Contact) -> f64| output(py, lead(None), found.iter().map(f).collect());
    let vec3 = |f: &dyn Fn(&Contact) -> Vec3| {
        output(
            py,
            lead(Some(3)),
            found.iter().flat_map(|c| f(c).iter().copied().collect::<Vec<_>>()).collect(),
        )
    };
    let ints = |f: &dyn Fn(&Contact) -> i64| -> PyResult<Bound<'py, PyAny>> {
        let a = numpy::ndarray::ArrayD::from_shape_vec(lead(None), found.iter().map(f).collect())
            .map_err(|e| err(format!("internal shape error: {e}")))?;
        Ok(numpy::IntoPyArray::into_pyarray(a, py).into_any())
    };
    let bools = |f: &dyn Fn(&Contact) -> bool| -> PyResult<Bound<'py, PyAny>> {
        let a = numpy::ndarray::ArrayD::from_shape_vec(lead(None), found.iter().map(f).collect())
            .map_err(|e| err(format!("internal shape error: {e}")))?;
        Ok(numpy::IntoPyArray::into_pyarray(a, py).into_any())
    };
    let d = pyo3::types::PyDict::new(py);
    d.set_item("state", ints(&|c| i64::from(c.state.code()))?)?;
    d.set_item("located", bools(&|c| c.is_located())?)?;
    d.set_item("link", ints(&|c| if c.is_located() { c.link as i64 } else { -1 })?)?;
    d.set_item("point", vec3(&|c| c.point)?)?;
    d.set_item("normal", vec3(&|c| c.normal)?)?;
    d.set_item("force", vec3(&|c| c.force)?)?;
    d.set_item("line_moment", scalar(&|c| c.line_moment_nm)?)?;
    d.set_item("miss", scalar(&|c| c.miss_m)?)?;
    d.set_item("torque_residual", scalar(&|c| c.torque_residual_nm)?)?;
    d.set_item("next_candidate", scalar(&|c| c.next_candidate_m)?)?;
    d.set_item("candidates", ints(&|c| c.candidates as i64)?)?;
    d.set_item("ambiguous", bools(&|c| c.ambiguous)?)?;
    Ok(d)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Robot>()?;
    Ok(())
}
