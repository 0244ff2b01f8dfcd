//! The simulated JR3's filter stages F0-F6, measured: delay (step response to 50 % and to
//! 99.9 %, and the low-frequency group delay), gain at 250 Hz (the Nyquist frequency of the
//! 500 Hz loop that samples it: what aliases), and the noise the 500 Hz loop sees of the
//! simulator's white sensor noise (`SensorModel::LAB`: 0.05 N on Fx, 0.004 N·m on Mx per
//! 8 kHz sample). The numbers of docs/sensor.md:
//!
//! ```sh
//! cargo run --release -p kraken-hal --example filter_stages
//! ```

use kraken_hal::FilterStage;
use kraken_hal::sim::SensorModel;
use kraken_hal::sim::filter::{JR3_RATE_HZ, Jr3Cascade};
use kraken_rng::Rng;

fn main() {
    let dt = 1.0 / JR3_RATE_HZ;
    println!(
        "| stage | cut-off (Hz) | step 50 % (ms) | step 99.9 % (ms) | group delay (ms) | gain at 250 Hz | Fx noise at 500 Hz (N) | Mx noise (N·m) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for stage in FilterStage::ALL {
        let fc = stage.cutoff_hz();
        // Step response: a long enough record for F6 (0.49 Hz).
        let n = (JR3_RATE_HZ * (8.0 / fc).max(0.05)) as usize;
        let mut c = Jr3Cascade::new([0.0; 6]);
        let (mut t50, mut t999, mut area) = (None, None, 0.0);
        for i in 0..n {
            c.push(&[1.0; 6]);
            let y = c.output(stage)[0];
            // Group delay at DC = integral of (1 - step response).
            area += (1.0 - y) * dt;
            let t = (i + 1) as f64 * dt;
            if t50.is_none() && y >= 0.5 {
                t50 = Some(t);
            }
            if t999.is_none() && y >= 0.999 {
                t999 = Some(t);
            }
        }
        // Gain at 250 Hz: the amplitude of a sine over its last 20 periods, after ten times
        // the stage's delay.
        let mut c = Jr3Cascade::new([0.0; 6]);
        let periods = (10.0 * 250.0 / fc).max(40.0);
        let m = (JR3_RATE_HZ * periods / 250.0) as usize;
        let mut peak = 0.0_f64;
        for i in 0..m {
            let x = (core::f64::consts::TAU * 250.0 * i as f64 * dt).sin();
            c.push(&[x; 6]);
            if i > m - (JR3_RATE_HZ * 20.0 / 250.0) as usize {
                peak = peak.max(c.output(stage)[0].abs());
            }
        }
        // Noise: the simulator's white noise through the cascade, read every 2 ms.
        let noise = SensorModel::LAB.noise_std;
        let mut c = Jr3Cascade::new([0.0; 6]);
        let mut rng = Rng::new(7);
        let warm = (JR3_RATE_HZ * 20.0 / fc.min(1000.0)) as usize;
        let reads = 200_000usize;
        let (mut s, mut s2, mut sm, mut sm2) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..warm + reads * 16 {
            let x: [f64; 6] = core::array::from_fn(|k| noise[k] * rng.normal());
            c.push(&x);
            if i >= warm && (i - warm).is_multiple_of(16) {
                let y = c.output(stage);
                s += y[0];
                s2 += y[0] * y[0];
                sm += y[3];
                sm2 += y[3] * y[3];
            }
        }
        let k = reads as f64;
        let std = |s: f64, s2: f64| (s2 / k - (s / k).powi(2)).max(0.0).sqrt();
        println!(
            "| {} | {} | {:.3} | {:.2} | {:.3} | {:.3e} | {:.2e} | {:.2e} |",
            stage.name(),
            if stage == FilterStage::F0 { "8000 (raw)".to_owned() } else { format!("{fc:.2}") },
            t50.map_or(f64::NAN, |t| t * 1e3 - dt * 1e3),
            t999.map_or(f64::NAN, |t| t * 1e3 - dt * 1e3),
            area * 1e3,
            peak,
            std(s, s2),
            std(sm, sm2),
        );
    }
}
