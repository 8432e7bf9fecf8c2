//! Time of one tactile map from a cylinder pose, for each taxel model.
//! Target (issue 2): an Expanded map in under 20 us on the project's 2-core machine.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, criterion_group, criterion_main};
use locotouch_tactile::{
    ObjectShape, ReplayConfig, Replayer, TactileModel, TaxelModel, pose_xyz_yaw,
};

fn bench_replay(c: &mut Criterion) {
    let cylinder = ObjectShape::Cylinder {
        radius_m: 0.05,
        length_m: 0.30,
    };
    let poses = [
        ("yaw0", pose_xyz_yaw(0.01, 0.0, 0.143, 0.0)),
        ("yaw30", pose_xyz_yaw(0.0, 0.0, 0.143, 30f64.to_radians())),
    ];
    for model in TaxelModel::ALL {
        let mut replayer = Replayer::new(TactileModel::go1(model), ReplayConfig::default())
            .expect("default config is valid");
        let mut forces = replayer.model().zero_forces();
        let mut map = replayer.model().zero_map();
        for (name, pose) in &poses {
            c.bench_function(&format!("map_{model}_{name}"), |b| {
                b.iter(|| {
                    replayer
                        .replay_map(
                            &cylinder,
                            std::hint::black_box(pose),
                            1.0,
                            &mut forces,
                            &mut map,
                        )
                        .expect("valid input");
                    std::hint::black_box(map.count_active())
                })
            });
        }
    }
}

criterion_group!(benches, bench_replay);
criterion_main!(benches);
