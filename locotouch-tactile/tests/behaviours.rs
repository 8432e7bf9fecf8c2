//! Behaviours of the tactile models, replay, signal chain, parser and calibration.

#![allow(clippy::unwrap_used)]

use locotouch_tactile::{
    CalibrationConfig, Calibrator, ContactPoint, MemoryTransport, ObjectShape, RawFrame,
    ReplayConfig, Replayer, SensorLayout, SensorReader, SignalChain, SignalChainConfig,
    SlideSample, TactileError, TactileModel, TaxelForces, TaxelMap, TaxelModel, decode_frame,
    estimate_footprint, pose_xyz_yaw,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Duration;

fn map_of(model: TaxelModel, shape: &ObjectShape, x: f64, y: f64, yaw: f64, mass: f64) -> TaxelMap {
    let mut r = Replayer::new(TactileModel::go1(model), ReplayConfig::default()).unwrap();
    let mut f = r.model().zero_forces();
    let mut m = r.model().zero_map();
    r.replay_map(shape, &pose_xyz_yaw(x, y, 0.15, yaw), mass, &mut f, &mut m)
        .unwrap();
    m
}

fn cylinder() -> impl Strategy<Value = ObjectShape> {
    (0.03f64..0.07, 0.10f64..0.15)
        .prop_map(|(radius_m, length_m)| ObjectShape::Cylinder { radius_m, length_m })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn expanded_is_a_superset_of_intersect_for_the_same_contacts(
        contacts in prop::collection::vec((-0.14f64..0.14, -0.1f64..0.1, 0.0f64..2.0), 0..40)
    ) {
        let contacts: Vec<ContactPoint> = contacts
            .into_iter()
            .map(|(x, y, f)| ContactPoint { x_in_base_m: x, y_in_base_m: y, normal_force_n: f })
            .collect();
        let mut inter = TactileModel::go1(TaxelModel::Intersect);
        let mut exp = TactileModel::go1(TaxelModel::Expanded);
        let (mut fi, mut fe) = (inter.zero_forces(), exp.zero_forces());
        inter.forces_from_contacts(&contacts, &mut fi).unwrap();
        exp.forces_from_contacts(&contacts, &mut fe).unwrap();
        for (a, b) in fi.force_n().iter().zip(fe.force_n()) {
            prop_assert!(b >= a);
        }
        let (mut mi, mut me) = (inter.zero_map(), exp.zero_map());
        inter.binarize(&fi, &mut mi).unwrap();
        exp.binarize(&fe, &mut me).unwrap();
        for (a, b) in mi.bits().iter().zip(me.bits()) {
            prop_assert!(!a || *b);
        }
    }

    #[test]
    fn expanded_replay_is_a_superset_of_intersect_replay(
        shape in cylinder(), x in -0.04f64..0.04, y in -0.03f64..0.03, yaw in -0.5f64..0.5, mass in 0.5f64..2.5
    ) {
        let mi = map_of(TaxelModel::Intersect, &shape, x, y, yaw, mass);
        let me = map_of(TaxelModel::Expanded, &shape, x, y, yaw, mass);
        for (a, b) in mi.bits().iter().zip(me.bits()) {
            prop_assert!(!a || *b);
        }
    }

    /// The object must lie on the supporting plate in both poses (otherwise the supported
    /// length, and with it the load per length, changes): cylinders up to 0.12 m long within
    /// 15 mm of the centre line stay inside the +-0.097 m support after a one-pitch shift.
    #[test]
    fn shifting_the_pose_by_one_pitch_shifts_the_map_by_one_row_or_column(
        shape in (0.03f64..0.07, 0.10f64..0.12).prop_map(|(radius_m, length_m)| ObjectShape::Cylinder { radius_m, length_m }),
        x in -0.03f64..0.03, y in -0.015f64..0.015, yaw in -0.5f64..0.5, mass in 0.5f64..2.5,
        model in prop::sample::select(vec![TaxelModel::Intersect, TaxelModel::Expanded])
    ) {
        let l = SensorLayout::go1_back();
        let base = map_of(model, &shape, x, y, yaw, mass);
        // One row pitch towards the back: row r becomes row r + 1.
        let back = map_of(model, &shape, x - l.row_pitch_m, y, yaw, mass);
        for r in 0..l.rows - 1 {
            for c in 0..l.cols {
                prop_assert_eq!(base.get0(r, c), back.get0(r + 1, c), "row shift at ({}, {})", r, c);
            }
        }
        // One column pitch to the right: column c becomes column c + 1.
        let right = map_of(model, &shape, x, y - l.col_pitch_m, yaw, mass);
        for r in 0..l.rows {
            for c in 0..l.cols - 1 {
                prop_assert_eq!(base.get0(r, c), right.get0(r, c + 1), "column shift at ({}, {})", r, c);
            }
        }
    }

    #[test]
    fn mirrored_poses_give_mirrored_maps(
        shape in cylinder(), x in -0.04f64..0.04, y in -0.03f64..0.03, yaw in -0.5f64..0.5, mass in 0.5f64..2.5,
        model in prop::sample::select(TaxelModel::ALL.to_vec())
    ) {
        let l = SensorLayout::go1_back();
        let m = map_of(model, &shape, x, y, yaw, mass);
        // Mirror about the body's x axis (left <-> right): columns reverse.
        let lr = map_of(model, &shape, x, -y, -yaw, mass);
        // Mirror about the body's y axis (front <-> back): rows reverse.
        let fb = map_of(model, &shape, -x, y, -yaw, mass);
        for r in 0..l.rows {
            for c in 0..l.cols {
                prop_assert_eq!(m.get0(r, c), lr.get0(r, l.cols - 1 - c));
                prop_assert_eq!(m.get0(r, c), fb.get0(l.rows - 1 - r, c));
            }
        }
    }

    #[test]
    fn the_parser_survives_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..1200)) {
        let _ = decode_frame(&bytes, 17, 13);
        if bytes.len() >= 442 {
            let _ = decode_frame(&bytes[..442], 17, 13);
        }
    }

    #[test]
    fn the_reader_survives_arbitrary_responses(
        responses in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..900), 0..8)
    ) {
        let mut t = MemoryTransport::new();
        for r in &responses {
            t.push_response(r.clone());
        }
        let mut reader = SensorReader::new(t, 17, 13, Duration::from_millis(1));
        for _ in 0..responses.len() + 2 {
            let _ = reader.read_frame();
        }
        let s = reader.stats();
        prop_assert_eq!((s.frames_ok + s.frames_short + s.frames_corrupt) as usize, responses.len() + 2);
    }

    #[test]
    fn a_well_formed_frame_round_trips(counts in prop::collection::vec(0u16..1024, 221)) {
        let f = RawFrame::from_counts(17, 13, counts).unwrap();
        prop_assert_eq!(decode_frame(&f.encode(), 17, 13).unwrap(), f);
    }
}

#[test]
fn flips_occur_at_the_configured_rate() {
    for (seed, rate) in [(1u64, 0.005), (2, 0.02)] {
        let cfg = SignalChainConfig {
            flip_on_prob: rate,
            flip_off_prob: rate,
            ..SignalChainConfig::default()
        };
        let mut chain = SignalChain::new(cfg, 17, 13, seed).unwrap();
        let none = TaxelForces::zeros(17, 13);
        let mut all = TaxelForces::zeros(17, 13);
        all.force_n_mut().fill(1.0);
        let readings = 2000;
        let (mut on, mut off) = (0usize, 0usize);
        // One reading per call: step exactly at the 40 Hz ticks, with no latency effect on counts
        // (every reading is eventually output; count the readings themselves via a zero-latency chain).
        let cfg0 = SignalChainConfig {
            latency_min_s: 0.0,
            latency_max_s: 0.0,
            ..chain.config().clone()
        };
        chain = SignalChain::new(cfg0, 17, 13, seed).unwrap();
        for k in 0..readings {
            let t = k as f64 / 40.0;
            on += chain.step(t, &none).unwrap().count_active();
        }
        for k in readings..2 * readings {
            let t = k as f64 / 40.0;
            off += 221 - chain.step(t, &all).unwrap().count_active();
        }
        let n = (readings * 221) as f64;
        let sigma = (rate * (1.0 - rate) / n).sqrt();
        let (p_on, p_off) = (on as f64 / n, off as f64 / n);
        assert!(
            (p_on - rate).abs() < 5.0 * sigma,
            "on-rate {p_on} for {rate}"
        );
        assert!(
            (p_off - rate).abs() < 5.0 * sigma,
            "off-rate {p_off} for {rate}"
        );
    }
}

#[test]
fn threshold_offsets_are_drawn_once_per_sensor_within_bounds() {
    let mut chain = SignalChain::new(SignalChainConfig::default(), 17, 13, 11).unwrap();
    let offsets = chain.threshold_offsets_n().to_vec();
    assert!(offsets.iter().all(|o| o.abs() <= 0.01));
    assert!(
        offsets.iter().any(|o| o.abs() > 0.005),
        "offsets should spread over +-0.01 N"
    );
    chain.reset(5.0);
    assert_eq!(chain.threshold_offsets_n(), &offsets[..]);
    // A force between 0.04 and 0.06 N is read according to each taxel's own threshold.
    let mut f = TaxelForces::zeros(17, 13);
    f.force_n_mut().fill(0.05);
    let quiet = SignalChainConfig {
        flip_on_prob: 0.0,
        flip_off_prob: 0.0,
        latency_min_s: 0.0,
        latency_max_s: 0.0,
        ..SignalChainConfig::default()
    };
    let mut chain = SignalChain::new(quiet, 17, 13, 11).unwrap();
    let map = chain.step(0.0, &f).unwrap().clone();
    for (bit, off) in map.bits().iter().zip(chain.threshold_offsets_n()) {
        assert_eq!(*bit, 0.05 > 0.05 + off);
    }
}

/// A ball (point contact, 1 N) slid along one line of taxels under a footprint of known size,
/// its tracked position noisy.
fn synthetic_slide(
    footprint_x_m: f64,
    footprint_y_m: f64,
    along_row: bool,
    seed: u64,
) -> Vec<SlideSample> {
    let layout = SensorLayout::go1_back();
    let cfg = locotouch_tactile::ModelConfig {
        model: TaxelModel::Expanded,
        expanded_size_x_m: footprint_x_m,
        expanded_size_y_m: footprint_y_m,
        ..Default::default()
    };
    let mut model = TactileModel::new(layout.clone(), cfg).unwrap();
    let mut forces = model.zero_forces();
    let mut map = model.zero_map();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let [x9, y7, _] = layout.center_in_base(9, 7).unwrap();
    let mut samples = Vec::new();
    let mut p = -0.09;
    while p <= 0.09 {
        let (x, y) = if along_row {
            (x9 + 0.002, p)
        } else {
            (p, y7 - 0.002)
        };
        let contact = ContactPoint {
            x_in_base_m: x,
            y_in_base_m: y,
            normal_force_n: 1.0,
        };
        model.forces_from_contacts(&[contact], &mut forces).unwrap();
        model.binarize(&forces, &mut map).unwrap();
        let active = if along_row {
            (0..layout.cols).map(|c| map.get0(8, c)).collect()
        } else {
            (0..layout.rows).map(|r| map.get0(r, 6)).collect()
        };
        let noise: f64 = rng.random_range(-0.0003..0.0003);
        samples.push(SlideSample {
            position_m: p + noise,
            active,
        });
        p += 0.00025;
    }
    samples
}

#[test]
fn the_footprint_is_recovered_from_synthetic_slides_within_half_a_millimetre() {
    for (fx, fy) in [(0.0183, 0.0175), (0.0160, 0.0150), (0.0200, 0.0195)] {
        let along_row = estimate_footprint(&synthetic_slide(fx, fy, true, 1), 0.0128).unwrap();
        assert!(
            (along_row.footprint_m - fy).abs() < 0.0005,
            "y: {} vs {fy}",
            along_row.footprint_m
        );
        assert!(along_row.regions >= 10);
        let along_col = estimate_footprint(&synthetic_slide(fx, fy, false, 2), 0.0143).unwrap();
        assert!(
            (along_col.footprint_m - fx).abs() < 0.0005,
            "x: {} vs {fx}",
            along_col.footprint_m
        );
        assert!(along_col.regions >= 10);
    }
}

#[test]
fn replay_matches_a_fine_reference() {
    let fine = ReplayConfig {
        sample_spacing_m: 0.0005,
        patch_samples: 64,
        ..ReplayConfig::default()
    };
    let mut reference = Replayer::new(TactileModel::go1(TaxelModel::Expanded), fine).unwrap();
    let mut fast = Replayer::new(
        TactileModel::go1(TaxelModel::Expanded),
        ReplayConfig::default(),
    )
    .unwrap();
    let mut f = fast.model().zero_forces();
    let (mut a, mut b) = (fast.model().zero_map(), fast.model().zero_map());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut differ, mut active) = (0, 0);
    let poses = 60;
    for _ in 0..poses {
        let shape = ObjectShape::Cylinder {
            radius_m: rng.random_range(0.03..0.07),
            length_m: rng.random_range(0.1..0.4),
        };
        let pose = pose_xyz_yaw(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.04..0.04),
            0.15,
            rng.random_range(-0.52..0.52),
        );
        let mass = rng.random_range(0.5..2.5);
        reference
            .replay_map(&shape, &pose, mass, &mut f, &mut a)
            .unwrap();
        fast.replay_map(&shape, &pose, mass, &mut f, &mut b)
            .unwrap();
        differ += a.hamming(&b).unwrap();
        active += a.count_active();
    }
    let frac = differ as f64 / (poses * 221) as f64;
    assert!(active > poses * 10, "the poses should press many taxels");
    assert!(
        frac < 0.005,
        "{differ} of {} taxels differ from the fine reference",
        poses * 221
    );
}

#[test]
fn bad_input_gets_typed_errors() {
    assert!(matches!(
        "gaussian".parse::<TaxelModel>(),
        Err(TactileError::UnknownModel(_))
    ));
    let mut r = Replayer::new(
        TactileModel::go1(TaxelModel::Expanded),
        ReplayConfig::default(),
    )
    .unwrap();
    let mut f = r.model().zero_forces();
    for shape in [
        ObjectShape::Cylinder {
            radius_m: f64::NAN,
            length_m: 0.3,
        },
        ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: -0.3,
        },
        ObjectShape::Box {
            size_m: [0.1, 0.0, 0.1],
        },
        ObjectShape::Sphere {
            radius_m: f64::INFINITY,
        },
    ] {
        assert!(matches!(
            r.replay(&shape, &pose_xyz_yaw(0.0, 0.0, 0.15, 0.0), 1.0, &mut f),
            Err(TactileError::InvalidParameter { .. })
        ));
    }
    let ok = ObjectShape::Sphere { radius_m: 0.03 };
    assert!(matches!(
        r.replay(&ok, &pose_xyz_yaw(0.0, f64::NAN, 0.15, 0.0), 1.0, &mut f),
        Err(TactileError::NonFinitePose { .. })
    ));
    assert!(matches!(
        r.replay(&ok, &pose_xyz_yaw(0.0, 0.0, 0.15, 0.0), f64::NAN, &mut f),
        Err(TactileError::InvalidParameter { .. })
    ));
    let bad_layout = SensorLayout {
        row_pitch_m: -0.01,
        ..SensorLayout::go1_back()
    };
    assert!(TactileModel::new(bad_layout, Default::default()).is_err());
    assert!(
        Calibrator::new(
            CalibrationConfig {
                baseline_frames: 0,
                ..Default::default()
            },
            221
        )
        .is_err()
    );
    // A recording line with a bad character is an error, not a silently wrong map.
    assert!(TaxelMap::from_bit_string(17, 13, &"2".repeat(221)).is_err());
}
