//! Every kernel runs without touching the heap: a counting global allocator sees no
//! allocation on this thread while FK, Jacobians, RNEA, the base wrench, the mass
//! matrix, forward dynamics and the regressors run, at 2 and 7 joints.

mod common;

use common::Rng;
use kraken_dynamics::{Chain, JointVector, models};
use kraken_testkit::{CountingAllocator, allocations, assert_counting};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn exercise<const N: usize, const P: usize, const R: usize, const Q: usize>(
    chain: &Chain<N>,
    seed: u64,
) -> f64 {
    let mut rng = Rng::new(seed);
    let base = rng.base_motion();
    let states: Vec<[JointVector<N>; 3]> = (0..32)
        .map(|_| [rng.joints(chain.dof(), 3.0), rng.joints(chain.dof(), 2.0), rng.joints(chain.dof(), 5.0)])
        .collect();
    let before = allocations();
    let mut sink = 0.0;
    for _ in 0..10 {
        for [q, qd, qdd] in &states {
            sink += chain.tool_pose(q).translation.x;
            sink += chain.link_poses(q)[0].translation.y;
            sink += chain.tool_jacobian(q)[(0, 0)];
            sink += chain.tool_kinematics(q).position().z;
            sink += chain.point_jacobian(q, 0, &kraken_dynamics::Vec3::x()).map(|j| j[(1, 0)]).unwrap_or(0.0);
            sink += chain.rnea(q, qd, qdd, &base)[0];
            sink += chain.base_wrench(q, qd, qdd, &base)[2];
            sink += chain.mass_matrix(q)[(0, 0)];
            sink += chain.forward_dynamics(q, qd, qdd, &base, None).map(|a| a[0]).unwrap_or(0.0);
            sink += chain.joint_regressor::<P>(q, qd, qdd, &base)[(0, 0)];
            sink += chain.base_regressor::<P>(q, qd, qdd, &base)[(2, 0)];
            sink += chain.combined_regressor::<R, Q>(q, qd, qdd, &base)[(6, 0)];
            sink += chain.kinetic_energy(q, qd, &base);
        }
    }
    sink += f64::from(chain.consistency().is_consistent());
    assert_eq!(allocations() - before, 0, "the kernels allocated");
    sink
}

#[test]
fn kernels_do_not_allocate() {
    assert_counting();

    assert!(exercise::<2, 20, 8, 24>(&models::lab_2dof(), 1).is_finite());
    assert!(exercise::<7, 70, 13, 84>(&models::kraken_7dof(), 2).is_finite());
}
