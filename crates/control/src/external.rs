//! The external wrench from the base sensor: what the sensor reads, less its bias, less what
//! the arm's own motion and weight explain (the dynamic model), and where it may act.
//!
//! With `W_b` the wrench the base exerts on the arm (dynamics crate convention) the arm obeys
//! `W_b + W_ext = W_model(q, qd, qdd)`, the model's base wrench with no external load. The
//! sensor reads the load on itself, `-W_b` in its own frame, plus a bias. So
//! `W_ext = W_model - (W_meas - bias)`, all in the base frame about its origin.

use kraken_dynamics::{
    BaseMotion, Chain, JointVector, Pose, ToolKinematics, Vec3, Wrench, point_wrench, wrench_to_frame,
};
use nalgebra::Vector6;

/// The estimate of one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalEstimate<const N: usize> {
    /// External wrench on the arm, base frame about the base origin `[F; M]` (N, N·m).
    pub wrench_base: Wrench,
    /// The pure force at the tool that best explains it (least squares), base frame (N).
    pub tool_force: Vec3,
    /// Joint torques of that tool force, `J_tool^T [F; 0]` (N·m).
    pub tau_ext: JointVector<N>,
    /// Share of the external wrench a tool force cannot explain, `|r| / |W_ext|`, 0..1:
    /// near 0 for contact at the tool, large when the contact is elsewhere.
    pub unexplained: f64,
    /// The model's joint torques at the state, `M qdd + c + g` without friction (N·m), from
    /// the pass that gives its base wrench: less the motors' torques, the external joint
    /// torques.
    pub model_torque: JointVector<N>,
}

/// Base-sensor external wrench estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalWrenchEstimator {
    sensor_in_base: Pose,
    bias_base: Wrench,
    /// Wrenches smaller than this (N) are not split into tool force and residual.
    floor_n: f64,
}

impl ExternalWrenchEstimator {
    /// An estimator for a sensor at `sensor_in_base`, with no bias yet (tare before use).
    pub fn new(sensor_in_base: Pose) -> Self {
        Self { sensor_in_base, bias_base: Wrench::zeros(), floor_n: 0.05 }
    }

    /// The wrench the base exerts on the arm (base frame, about its origin) from a sensor
    /// reading (the load on the sensor, sensor frame), bias included.
    pub fn measured_base_wrench(&self, reading_sensor: &[f64; 6]) -> Wrench {
        let load = Vector6::from_column_slice(reading_sensor);
        wrench_to_frame(&(-load), &self.sensor_in_base.inverse())
    }

    /// Tare in any pose at rest with no external load: the bias is what the model does not
    /// explain, `bias = W_meas - W_model(q, 0, 0)`.
    pub fn tare<const N: usize>(
        &mut self,
        chain: &Chain<N>,
        q: &JointVector<N>,
        reading_sensor: &[f64; 6],
        base: &BaseMotion,
    ) {
        let z = JointVector::<N>::zeros();
        self.bias_base = self.unexplained(chain, q, &z, &z, reading_sensor, base);
    }

    /// What the model does not explain of one reading at state `(q, qd, qdd)`,
    /// `W_meas - W_model(q, qd, qdd)` (base frame): the bias, when nothing touches the arm.
    /// A tare averages it over many cycles ([`Self::set_bias`]), so an arm that still
    /// settles (a small oscillation of a heavy arm under its PD) leaves no inertial share in
    /// the bias.
    pub fn unexplained<const N: usize>(
        &self,
        chain: &Chain<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        reading_sensor: &[f64; 6],
        base: &BaseMotion,
    ) -> Wrench {
        self.measured_base_wrench(reading_sensor) - chain.base_wrench(q, qd, qdd, base)
    }

    /// Set the bias (base frame), the mean of [`Self::unexplained`] over a tare.
    pub fn set_bias(&mut self, bias_base: Wrench) {
        self.bias_base = bias_base;
    }

    /// The bias found by the last tare (base frame).
    pub fn bias(&self) -> &Wrench {
        &self.bias_base
    }

    /// The external wrench at state `(q, qd, qdd)`, and the tool force that explains it;
    /// `tool` is the chain's [`ToolKinematics`] at `q` (the cycle computes it once).
    #[allow(clippy::too_many_arguments)] // the state, the reading and the cycle's workspace
    pub fn estimate<const N: usize>(
        &self,
        chain: &Chain<N>,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        tool: &ToolKinematics<N>,
        reading_sensor: &[f64; 6],
        base: &BaseMotion,
    ) -> ExternalEstimate<N> {
        let model = chain.inverse_dynamics(q, qd, qdd, base, None);
        self.compare(&model.base_wrench, &model.torque, tool, reading_sensor)
    }

    /// The external wrench from the model's base wrench `model_wrench` (as the sensor
    /// would read it: through [`crate::delay::SensorFilterReplica`] for a delay-consistent
    /// estimate, else the model's own) and its joint torques `model_torque`.
    pub fn compare<const N: usize>(
        &self,
        model_wrench: &Wrench,
        model_torque: &JointVector<N>,
        tool: &ToolKinematics<N>,
        reading_sensor: &[f64; 6],
    ) -> ExternalEstimate<N> {
        let w = model_wrench - (self.measured_base_wrench(reading_sensor) - self.bias_base);
        let (tool_force, unexplained) = tool_force(&w, &tool.position(), self.floor_n);
        let tau_ext = tool.linear_jacobian().transpose() * tool_force;
        ExternalEstimate { wrench_base: w, tool_force, tau_ext, unexplained, model_torque: *model_torque }
    }
}

/// Least-squares pure force at point `p` for a wrench `w = [F; M]` about the origin:
/// minimise `|[F; p x F] - w|²`, i.e. `(I + skew(p)ᵀ skew(p)) F = f + skew(p)ᵀ m`. Returns the
/// force and the unexplained share `|residual| / |w|` (0 below `floor_n`).
pub fn tool_force(w: &Wrench, p: &Vec3, floor_n: f64) -> (Vec3, f64) {
    let f = Vec3::new(w[0], w[1], w[2]);
    let m = Vec3::new(w[3], w[4], w[5]);
    // skew(p)ᵀ m = m x p; skew(p)ᵀ skew(p) = |p|² 1 - p pᵀ, so the matrix is a 1 - p pᵀ
    // with a = 1 + |p|², whose inverse (Sherman-Morrison, a - |p|² = 1) is (1 + p pᵀ) / a.
    let rhs = f + m.cross(p);
    let force = (rhs + p * p.dot(&rhs)) / (1.0 + p.norm_squared());
    let residual = w - point_wrench(p, &force);
    let norm = w.norm();
    let share = if norm > floor_n { (residual.norm() / norm).min(1.0) } else { 0.0 };
    (force, share)
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_dynamics::models;

    /// The closed form is the least-squares solution of `[1; skew(p)] F = w`, as an SVD
    /// of that 6 x 3 system gives it, for any wrench (explained or not).
    #[test]
    fn the_tool_force_is_the_least_squares_force() {
        let mut rng = kraken_testkit::Rng::new(4);
        let mut next = move || rng.uniform(-1.0, 1.0);
        for _ in 0..200 {
            let p = Vec3::new(next(), next(), next()) * 2.0;
            let w = Wrench::from_fn(|_, _| 10.0 * next());
            let (got, _) = tool_force(&w, &p, 0.0);
            let mut a = nalgebra::SMatrix::<f64, 6, 3>::zeros();
            a.fixed_view_mut::<3, 3>(0, 0).copy_from(&nalgebra::Matrix3::identity());
            a.fixed_view_mut::<3, 3>(3, 0).copy_from(&p.cross_matrix());
            let want = a.svd(true, true).solve(&w, 1e-12).unwrap();
            assert!((got - want).norm() < 1e-10 * (1.0 + want.norm()), "{got} vs {want}");
        }
    }

    #[test]
    fn a_tool_force_is_recovered_exactly_and_explains_everything() {
        let p = Vec3::new(0.2, -0.1, 0.5);
        let f = Vec3::new(1.0, -3.0, 2.0);
        let (got, share) = tool_force(&point_wrench(&p, &f), &p, 0.05);
        assert!((got - f).norm() < 1e-12 && share < 1e-12);
        // A force elsewhere (not on the tool's line of action) leaves a residual.
        let (_, share) = tool_force(&point_wrench(&(p + Vec3::new(0.0, 0.3, 0.0)), &f), &p, 0.05);
        assert!(share > 0.05, "{share}");
    }

    #[test]
    fn taring_in_any_pose_removes_the_bias_and_the_model_removes_the_weight() {
        let arm = models::lab_2dof();
        let q = JointVector::<2>::new(0.6, 1.1);
        let z = JointVector::<2>::zeros();
        let bias = Wrench::new(1.5, -0.8, 3.0, 0.1, -0.05, 0.02);
        // A sensor reading: the load (minus the base wrench) plus bias, sensor = base frame.
        let reading = |w: Wrench| -> [f64; 6] { core::array::from_fn(|k| -w[k] + bias[k]) };
        let mut est = ExternalWrenchEstimator::new(Pose::identity());
        est.tare(&arm, &q, &reading(arm.base_wrench(&q, &z, &z, &BaseMotion::EARTH)), &BaseMotion::EARTH);
        // Now push at the tool in another pose: the base wrench loses that push.
        let q2 = JointVector::<2>::new(-0.2, 0.7);
        let push = Vec3::new(0.0, 2.0, -1.0);
        let tip = arm.tool_pose(&q2).translation.vector;
        let w_b = arm.base_wrench(&q2, &z, &z, &BaseMotion::EARTH) - point_wrench(&tip, &push);
        let e = est.estimate(&arm, &q2, &z, &z, &arm.tool_kinematics(&q2), &reading(w_b), &BaseMotion::EARTH);
        // The tare's bias cancels exactly in the new pose, and the model removes the weight.
        assert!((e.tool_force - push).norm() < 1e-9, "{}", e.tool_force);
        assert!(e.unexplained < 1e-9);
    }
}
