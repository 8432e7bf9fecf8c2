//! The Go1 and its load as frames and 3D primitives: no URDF, no mesh.
//!
//! Frames follow [`locotouch_go1::frames`] (the convention the ROS 2 bridge shares): `world`,
//! `base`, `<LEG>_hip|thigh|calf|foot`, `object`, `tactile`.

use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, Grid,
    PackedElementField, Pose, Quaternion, RawImage, SceneEntity, SceneUpdate, SpherePrimitive,
    Timestamp, Vector2, Vector3, packed_element_field::NumericType,
};
use locotouch_env::NUM_JOINTS;
use locotouch_gait::Leg;
use locotouch_go1::kinematics::{CALF_LENGTH_M, THIGH_LENGTH_M, THIGH_OFFSET_M, hip_in_base};
// The frame ids, joint names and leg odometry are the deployment's (the ROS 2 bridge uses
// the same), re-exported here where the views use them.
pub use locotouch_go1::frames::{
    BASE_FRAME, FOOT_RADIUS_M, JOINT_NAMES, LegOdometry, OBJECT_FRAME, TACTILE_FRAME, WORLD_FRAME,
    link_frame, rotate,
};
use locotouch_tactile::{ObjectShape, SensorLayout, TaxelMap};

/// The Go1's trunk as a box (the URDF's collision box), full sides, m.
pub const TRUNK_SIZE_M: [f64; 3] = [0.3762, 0.0935, 0.114];
/// A foxglove timestamp from nanoseconds since the Unix epoch.
pub fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new(
        (t_ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (t_ns % 1_000_000_000) as u32,
    )
}

fn v3(v: [f64; 3]) -> Vector3 {
    Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

/// `[w, x, y, z]` as a foxglove quaternion.
fn quat(q: [f64; 4]) -> Quaternion {
    Quaternion {
        w: q[0],
        x: q[1],
        y: q[2],
        z: q[3],
    }
}

fn axis_angle(axis: usize, angle: f64) -> [f64; 4] {
    let (s, c) = (0.5 * angle).sin_cos();
    let mut q = [c, 0.0, 0.0, 0.0];
    q[1 + axis] = s;
    q
}

fn transform(t_ns: u64, parent: &str, child: &str, p: [f64; 3], q: [f64; 4]) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(t_ns)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(v3(p)),
        rotation: Some(quat(q)),
    }
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(p)),
        orientation: Some(quat(q)),
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// The transforms of one instant: `world -> base` (if known), the twelve joints' chain for the
/// four legs, `base -> object` and `base -> tactile`. `q` in the environment's joint order,
/// rad; poses `[x, y, z, qw, qx, qy, qz]`, m.
pub fn frame_transforms(
    t_ns: u64,
    base_in_world: Option<[f64; 7]>,
    q: &[f64; NUM_JOINTS],
    object_in_base: [f64; 7],
    layout: &SensorLayout,
) -> FrameTransforms {
    let split = |p: [f64; 7]| ([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]);
    let mut transforms = Vec::with_capacity(19);
    if let Some(b) = base_in_world {
        let (p, r) = split(b);
        transforms.push(transform(t_ns, WORLD_FRAME, BASE_FRAME, p, r));
    }
    for (l, leg) in Leg::ALL.into_iter().enumerate() {
        let [q0, q1, q2] = [q[3 * l], q[3 * l + 1], q[3 * l + 2]];
        let hip = hip_in_base(leg).map(f64::from);
        let side = if leg.is_right() { -1.0 } else { 1.0 } * f64::from(THIGH_OFFSET_M);
        let (hip_f, thigh_f, calf_f, foot_f) = (
            link_frame(leg, "hip"),
            link_frame(leg, "thigh"),
            link_frame(leg, "calf"),
            link_frame(leg, "foot"),
        );
        transforms.push(transform(t_ns, BASE_FRAME, &hip_f, hip, axis_angle(0, q0)));
        transforms.push(transform(
            t_ns,
            &hip_f,
            &thigh_f,
            [0.0, side, 0.0],
            axis_angle(1, q1),
        ));
        transforms.push(transform(
            t_ns,
            &thigh_f,
            &calf_f,
            [0.0, 0.0, -f64::from(THIGH_LENGTH_M)],
            axis_angle(1, q2),
        ));
        transforms.push(transform(
            t_ns,
            &calf_f,
            &foot_f,
            [0.0, 0.0, -f64::from(CALF_LENGTH_M)],
            [1.0, 0.0, 0.0, 0.0],
        ));
    }
    let (p, r) = split(object_in_base);
    transforms.push(transform(t_ns, BASE_FRAME, OBJECT_FRAME, p, r));
    transforms.push(transform(
        t_ns,
        BASE_FRAME,
        TACTILE_FRAME,
        [0.0, 0.0, layout.plane_z_m],
        [1.0, 0.0, 0.0, 0.0],
    ));
    FrameTransforms { transforms }
}

/// The robot's links and the object as primitives locked to their frames: sent once (and
/// again now and then for a reader that seeks), moved by the transforms alone.
pub fn scene_update(t_ns: u64, object: Option<&ObjectShape>) -> SceneUpdate {
    let ts = Some(timestamp(t_ns));
    let entity = |frame: &str, id: &str| SceneEntity {
        timestamp: ts,
        frame_id: frame.into(),
        id: id.into(),
        frame_locked: true,
        ..Default::default()
    };
    let id = [1.0, 0.0, 0.0, 0.0];
    let grey = color(0.55, 0.57, 0.6, 1.0);
    let dark = color(0.2, 0.2, 0.22, 1.0);
    let mut entities = vec![SceneEntity {
        cubes: vec![CubePrimitive {
            pose: pose([0.0; 3], id),
            size: Some(v3(TRUNK_SIZE_M)),
            color: grey,
        }],
        ..entity(BASE_FRAME, "trunk")
    }];
    let (thigh, calf) = (f64::from(THIGH_LENGTH_M), f64::from(CALF_LENGTH_M));
    for leg in Leg::ALL {
        entities.push(SceneEntity {
            cylinders: vec![CylinderPrimitive {
                // The hip motor: a short cylinder along x.
                pose: pose([0.0; 3], axis_angle(1, std::f64::consts::FRAC_PI_2)),
                size: Some(v3([0.08, 0.08, 0.06])),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: dark,
            }],
            ..entity(&link_frame(leg, "hip"), &format!("{}_hip", leg.name()))
        });
        entities.push(SceneEntity {
            cubes: vec![CubePrimitive {
                pose: pose([0.0, 0.0, -0.5 * thigh], id),
                size: Some(v3([0.04, 0.03, thigh])),
                color: grey,
            }],
            ..entity(&link_frame(leg, "thigh"), &format!("{}_thigh", leg.name()))
        });
        entities.push(SceneEntity {
            cylinders: vec![CylinderPrimitive {
                pose: pose([0.0, 0.0, -0.5 * calf], id),
                size: Some(v3([0.022, 0.022, calf])),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: dark,
            }],
            ..entity(&link_frame(leg, "calf"), &format!("{}_calf", leg.name()))
        });
        entities.push(SceneEntity {
            spheres: vec![SpherePrimitive {
                pose: pose([0.0; 3], id),
                size: Some(v3([2.0 * FOOT_RADIUS_M; 3])),
                color: color(0.1, 0.1, 0.1, 1.0),
            }],
            ..entity(&link_frame(leg, "foot"), &format!("{}_foot", leg.name()))
        });
    }
    if let Some(shape) = object {
        let orange = color(0.95, 0.55, 0.15, 0.85);
        let mut e = entity(OBJECT_FRAME, "object");
        match *shape {
            ObjectShape::Cylinder { radius_m, length_m } => {
                // Our cylinder's axis is its local y; foxglove's is z.
                e.cylinders.push(CylinderPrimitive {
                    pose: pose([0.0; 3], axis_angle(0, std::f64::consts::FRAC_PI_2)),
                    size: Some(v3([2.0 * radius_m, 2.0 * radius_m, length_m])),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: orange,
                });
            }
            ObjectShape::Box { size_m } => e.cubes.push(CubePrimitive {
                pose: pose([0.0; 3], id),
                size: Some(v3(size_m)),
                color: orange,
            }),
            ObjectShape::Sphere { radius_m } => e.spheres.push(SpherePrimitive {
                pose: pose([0.0; 3], id),
                size: Some(v3([2.0 * radius_m; 3])),
                color: orange,
            }),
        }
        entities.push(e);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The taxel map as an 8-bit grey image, one pixel a taxel: width = columns, height = rows,
/// row 1 (the front) on top, column 1 (the robot's left) on the left; 255 = contact.
pub fn taxel_image(t_ns: u64, map: &TaxelMap) -> RawImage {
    RawImage {
        timestamp: Some(timestamp(t_ns)),
        frame_id: TACTILE_FRAME.into(),
        width: map.cols() as u32,
        height: map.rows() as u32,
        encoding: "mono8".into(),
        step: map.cols() as u32,
        data: map
            .bits()
            .iter()
            .map(|&b| if b { 255u8 } else { 0 })
            .collect::<Vec<_>>()
            .into(),
    }
}

/// The taxel map as a grid on the skin in the 3D panel (field `contact`, uint8 0 or 1), each
/// cell at its taxel's place in the `tactile` frame.
///
/// The grid's columns run along -y (the map's columns, robot's left first) and its rows along
/// +x, so its data rows are the map's rows from the back (row 17) to the front (row 1).
pub fn taxel_grid(t_ns: u64, map: &TaxelMap, layout: &SensorLayout) -> Grid {
    let (rows, cols) = (map.rows(), map.cols());
    let mut data = Vec::with_capacity(rows * cols);
    for r in (0..rows).rev() {
        data.extend((0..cols).map(|c| u8::from(map.get0(r, c))));
    }
    let corner = [
        layout.row_center_x_m(rows.saturating_sub(1)) - 0.5 * layout.row_pitch_m,
        layout.col_center_y_m(0) + 0.5 * layout.col_pitch_m,
        0.0,
    ];
    Grid {
        timestamp: Some(timestamp(t_ns)),
        frame_id: TACTILE_FRAME.into(),
        // Grid x along base -y: a quarter turn about z.
        pose: pose(corner, axis_angle(2, -std::f64::consts::FRAC_PI_2)),
        column_count: cols as u32,
        cell_size: Some(Vector2 {
            x: layout.col_pitch_m,
            y: layout.row_pitch_m,
        }),
        row_stride: cols as u32,
        cell_stride: 1,
        fields: vec![PackedElementField {
            name: "contact".into(),
            offset: 0,
            r#type: NumericType::Uint8 as i32,
        }],
        data: data.into(),
    }
}

/// The layout of a recording's sensor (the Go1 back skin's geometry with the recording's
/// grid; another grid keeps the pitch and spreads from the same first taxel).
pub fn layout_for(rows: usize, cols: usize) -> SensorLayout {
    SensorLayout {
        rows,
        cols,
        ..SensorLayout::go1_back()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chain_of_transforms_puts_the_foot_where_the_kinematics_does() {
        let q: [f64; 12] = std::array::from_fn(|k| 0.1 + 0.2 * k as f64 * [1.0, -1.0][k % 2]);
        let tf = frame_transforms(
            0,
            None,
            &q,
            [0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0],
            &SensorLayout::go1_back(),
        );
        for (l, leg) in Leg::ALL.into_iter().enumerate() {
            // Compose base -> hip -> thigh -> calf -> foot.
            let (mut p, mut r) = ([0.0; 3], [1.0, 0.0, 0.0, 0.0]);
            for link in ["hip", "thigh", "calf", "foot"] {
                let t = tf
                    .transforms
                    .iter()
                    .find(|t| t.child_frame_id == link_frame(leg, link))
                    .unwrap();
                let tr = t.translation.unwrap();
                let rr = t.rotation.unwrap();
                let d = rotate(r, [tr.x, tr.y, tr.z]);
                p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
                r = mul(r, [rr.w, rr.x, rr.y, rr.z]);
            }
            let lq = [q[3 * l] as f32, q[3 * l + 1] as f32, q[3 * l + 2] as f32];
            let want = locotouch_go1::kinematics::foot_in_base(leg, lq);
            for i in 0..3 {
                assert!(
                    (p[i] - f64::from(want[i])).abs() < 1e-5,
                    "{leg:?} {p:?} {want:?}"
                );
            }
        }
    }

    fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    }

    #[test]
    fn the_grid_puts_each_cell_over_its_taxel() {
        let layout = SensorLayout::go1_back();
        let mut map = TaxelMap::for_layout(&layout);
        map.bits_mut()[2 * 13 + 5] = true; // row 3, column 6 (0-based 2, 5)
        let g = taxel_grid(0, &map, &layout);
        let pose = g.pose.unwrap();
        let (o, q) = (pose.position.unwrap(), pose.orientation.unwrap());
        let cell = g.cell_size.unwrap();
        let k = g.data.iter().position(|&b| b == 1).unwrap();
        let (row_in_grid, col) = (k / 13, k % 13);
        let local = [
            (col as f64 + 0.5) * cell.x,
            (row_in_grid as f64 + 0.5) * cell.y,
            0.0,
        ];
        let d = rotate([q.w, q.x, q.y, q.z], local);
        let at = [o.x + d[0], o.y + d[1]];
        assert!((at[0] - layout.row_center_x_m(2)).abs() < 1e-9, "{at:?}");
        assert!((at[1] - layout.col_center_y_m(5)).abs() < 1e-9, "{at:?}");
        // The image: row 3 from the top, column 6 from the left.
        let img = taxel_image(0, &map);
        assert_eq!((img.width, img.height), (13, 17));
        assert_eq!(img.data[2 * 13 + 5], 255);
        assert_eq!(img.data.iter().filter(|&&b| b == 255).count(), 1);
    }
}
