//! `Chain::from_urdf_str` on any text: never a panic; a chain that loads has limits that
//! pass `JointLimits::check`, and its own `to_urdf` loads back to the same joints. The
//! surface (`geometry_from_urdf_str`) of a file that loads: valid shapes on the chain's
//! links.
#![no_main]

use kraken_dynamics::HostChain;
use kraken_dynamics::urdf::{UrdfOptions, geometry_from_urdf_str};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let surface = geometry_from_urdf_str(text, UrdfOptions::default());
    let Ok(chain) = HostChain::from_urdf_str(text, UrdfOptions::default()) else { return };
    assert!(chain.dof() >= 1);
    if let Ok(s) = surface {
        s.geometry.check(chain.dof()).expect("colliders on the chain's links");
        assert!(s.geometry.colliders().iter().all(|c| c.shape.is_valid()));
    }
    for j in chain.joints() {
        j.limits.check().expect("a loaded chain holds possible limits");
    }
    let back = HostChain::from_urdf_str(&chain.to_urdf("fuzz"), UrdfOptions::default())
        .expect("a chain's own URDF loads");
    assert_eq!(back.dof(), chain.dof());
    for (a, b) in back.joints().iter().zip(chain.joints()) {
        assert_eq!(a.kind, b.kind);
        assert_eq!(a.limits, b.limits);
    }
});
