//! Alignment of the two streams: different rates and stamps are interpolated onto one
//! grid, and a hole in the encoder stream splits the log into two segments with no sample
//! made up inside the hole.

use kraken_identify::source::{SampleSink, Topics, read_samples};
use kraken_telemetry::log::{JointStateMsg, LogMeta, TopicWriter, WrenchMsg};

#[derive(Default)]
struct Collect {
    segments: Vec<f64>,
    samples: Vec<(f64, Vec<f64>, [f64; 6])>,
    ended: usize,
}

impl SampleSink for Collect {
    fn begin_segment(&mut self, rate_hz: f64) {
        self.segments.push(rate_hz);
    }
    fn sample(&mut self, t: f64, q: &[f64], wrench: &[f64; 6], effort: &[f64]) {
        assert!(effort.is_empty());
        self.samples.push((t, q.to_vec(), *wrench));
    }
    fn end_segment(&mut self) {
        self.ended += 1;
    }
}

#[test]
fn streams_are_aligned_and_a_hole_splits_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hole.mcap");
    let names = vec!["b".to_string(), "a".to_string()];
    let meta = LogMeta {
        joint_names: names.clone(),
        base_frame: "base".into(),
        sensor_frame: "jr3".into(),
        model: String::new(),
    };
    let mut log = TopicWriter::create(&path, &meta).unwrap();
    // Linear signals, so linear interpolation is exact: q_a = t, q_b = -2 t, Fx = 10 t.
    for k in 0..10_000u64 {
        let t = k as f64 * 1e-3 + 2.5e-4;
        let w = WrenchMsg {
            stamp_ns: (t * 1e9).round() as u64,
            frame_id: "jr3".into(),
            force: [10.0 * t, 0.0, 0.0],
            torque: [0.0; 3],
        };
        log.wrench("/base_wrench", &w).unwrap();
        if k % 2 == 0 && !(5_000..6_000).contains(&k) {
            let t = k as f64 * 1e-3;
            let js = JointStateMsg {
                stamp_ns: (t * 1e9).round() as u64,
                names: names.clone(),
                position: vec![-2.0 * t, t],
                velocity: vec![],
                effort: vec![],
            };
            log.joint_state("/joint_states", &js).unwrap();
        }
    }
    log.finish().unwrap();

    let mut sink = Collect::default();
    let model_order = vec!["a".to_string(), "b".to_string()];
    let stats = read_samples(&path, &Topics::default(), &model_order, None, &mut sink).unwrap();
    assert_eq!((stats.segments, sink.segments.len(), sink.ended), (2, 2, 2));
    assert!((stats.joint_state_rate_hz - 500.0).abs() < 1e-6 && (stats.wrench_rate_hz - 1000.0).abs() < 1e-6);
    assert!(!stats.efforts);
    // Times count from the log's first message: the wrench at 0.25 ms.
    for (t, q, w) in &sink.samples {
        let t = &(t + 2.5e-4);
        assert!(!(5.0 < *t && *t < 6.0), "a sample at {t} s, inside the hole");
        // Model order, whatever the log's order.
        assert!((q[0] - t).abs() < 1e-9 && (q[1] + 2.0 * t).abs() < 1e-9, "q at {t}: {q:?}");
        assert!((w[0] - 10.0 * t).abs() < 1e-9, "Fx at {t}: {}", w[0]);
    }
    // Every joint state both streams cover is a grid point: 2 500 before the hole (the
    // first wrench comes 0.25 ms after the first joint state), 2 000 after it, minus the
    // last one whose wrench bracket never closes.
    let n = sink.samples.len();
    assert!((4_495..=4_500).contains(&n), "{n} samples");
}
