//! The hydrodynamics sidecar (`kraken-hydro/1`) on any text: never a panic; an accepted
//! file round-trips through TOML, and applied to the submerged lab and 7-joint arms it
//! either leaves the chain as it was or leaves every link's hydrodynamics passing its check
//! (an unknown link name, likely on one of the two arms, is an accepted refusal).
#![no_main]

use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::{Chain, Water, models};
use kraken_formats::hydro::HydroFile;
use libfuzzer_sys::fuzz_target;

fn apply<const N: usize>(mut chain: Chain<N>, geometry: &Geometry, file: &HydroFile) {
    chain.submerge(Water::SEA, geometry).expect("a built-in arm submerges");
    let before = chain.clone();
    match file.apply(&mut chain) {
        Ok(()) => {
            assert_eq!(chain.water(), before.water(), "apply does not change the water");
            for h in chain.link_hydro() {
                h.check().expect("an applied link's hydrodynamics pass the check");
            }
        }
        // An unknown link (a name of the other arm) and every other refusal alike.
        Err(e) => assert_eq!(chain, before, "a refused file changed the chain: {e}"),
    }
}

fuzz_target!(|text: &str| {
    let Ok(file) = HydroFile::parse(text) else { return };
    let again = HydroFile::parse(&toml::to_string(&file).expect("an accepted file serializes"))
        .expect("its own TOML parses");
    assert_eq!(again, file);
    apply(models::lab_2dof(), &models::lab_2dof_geometry(), &file);
    apply(models::kraken_7dof(), &models::kraken_7dof_geometry(), &file);
});
