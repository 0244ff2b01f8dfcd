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
        robot: None,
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
    let stats = read_samples(&path, &Topics::default(), &model_order, None, None, &mut sink).unwrap();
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
    // Through a mounting (the sensor turned a quarter about z, 0.1 m above the base's
    // origin) the reading comes in the base frame about its origin: the force turned onto
    // y, and its moment about the origin `p x F = (0, 0, 0.1) x (0, 10 t, 0) = (-t, 0, 0)`.
    let mounting = kraken_formats::identification::SensorMounting {
        xyz_m: [0.0, 0.0, 0.1],
        rpy_rad: [0.0, 0.0, core::f64::consts::FRAC_PI_2],
    };
    let mut turned = Collect::default();
    read_samples(&path, &Topics::default(), &model_order, None, Some(&mounting), &mut turned).unwrap();
    assert_eq!(turned.samples.len(), sink.samples.len());
    for (t, _, w) in &turned.samples {
        let t = t + 2.5e-4;
        let expected = [0.0, 10.0 * t, 0.0, -t, 0.0, 0.0];
        assert!(w.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-9), "at {t}: {w:?}");
    }
    // Every joint state both streams cover is a grid point: 2 500 before the hole (the
    // first wrench comes 0.25 ms after the first joint state), 2 000 after it, minus the
    // last one whose wrench bracket never closes.
    let n = sink.samples.len();
    assert!((4_495..=4_500).contains(&n), "{n} samples");
}

/// A log whose joint states list the joints in another order part-way (a recorder restarted,
/// a bag merged) is read in the model's order throughout; one that drops a joint part-way
/// is refused, naming it, not read with the first message's order.
#[test]
fn joint_order_is_followed_when_it_changes_part_way() {
    let dir = tempfile::tempdir().unwrap();
    let meta = |names: &[String]| LogMeta {
        joint_names: names.to_vec(),
        base_frame: "base".into(),
        sensor_frame: "jr3".into(),
        model: String::new(),
        robot: None,
    };
    let (ab, ba) = (vec!["a".to_string(), "b".to_string()], vec!["b".to_string(), "a".to_string()]);
    let write = |name: &str, later: &[String]| {
        let path = dir.path().join(name);
        let mut log = TopicWriter::create(&path, &meta(&ab)).unwrap();
        for k in 0..2_000u64 {
            let t = k as f64 * 2e-3;
            let stamp_ns = (t * 1e9).round() as u64;
            let w = WrenchMsg { stamp_ns, frame_id: "jr3".into(), force: [t, 0.0, 0.0], torque: [0.0; 3] };
            log.wrench("/base_wrench", &w).unwrap();
            // q_a = t, q_b = -3 t, in whatever order the message lists them.
            let names = if k < 1_000 { ab.clone() } else { later.to_vec() };
            let position = names.iter().map(|n| if n == "a" { t } else { -3.0 * t }).collect();
            let js = JointStateMsg { stamp_ns, names, position, velocity: vec![], effort: vec![] };
            log.joint_state("/joint_states", &js).unwrap();
        }
        log.finish().unwrap();
        path
    };

    let reordered = write("reordered.mcap", &ba);
    let mut sink = Collect::default();
    read_samples(&reordered, &Topics::default(), &ab, None, None, &mut sink).unwrap();
    assert!(sink.samples.len() > 1_900, "{} samples", sink.samples.len());
    for (t, q, _) in &sink.samples {
        assert!((q[0] - t).abs() < 1e-9 && (q[1] + 3.0 * t).abs() < 1e-9, "q at {t}: {q:?}");
    }

    let dropped = write("dropped.mcap", &["a".to_string(), "c".to_string()]);
    let err =
        read_samples(&dropped, &Topics::default(), &ab, None, None, &mut Collect::default()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, kraken_identify::IdentifyError::JointNames { .. }) && text.contains('b'), "{text}");
}
