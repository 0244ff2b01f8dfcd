//! Print the base parameters of a built-in model: `cargo run -p kraken-identify --example
//! base_parameters -- lab_2dof [torques]`.

use kraken_dynamics::{BaseMotion, models};
use kraken_identify::{BaseStructure, Channels, Layout, row_model};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "lab_2dof".into());
    let torques = args.next().is_some_and(|a| a == "torques");
    let chain = models::builtin(&name).expect("a built-in model name");
    let model = row_model(&chain, BaseMotion::EARTH);
    let limits: Vec<(f64, f64)> = chain.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect();
    for offset in [false, true] {
        let channels = Channels { wrench: true, torques };
        let layout = Layout { dof: chain.dof(), motor: torques, offset };
        let s =
            BaseStructure::analyse(&*model, layout, channels, &limits, 1).expect("a model with parameters");
        println!(
            "{name}: channels {channels:?}, offset {offset}: {} of {} unknowns are base parameters",
            s.rank(),
            layout.len()
        );
        for i in 0..s.rank() {
            println!("  beta_{:<2} = {}", i + 1, s.definition(i));
        }
        let names = layout.names();
        let none: Vec<&str> = s.unidentifiable().iter().map(|&c| names[c].as_str()).collect();
        println!("  not seen at all: {none:?}");
    }
}
