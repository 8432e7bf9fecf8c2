//! The rotor-inertia (armature) model: the torque the links receive when the motors' rotors
//! absorb part of it (see the parent module's docs).
//!
//! With rotor inertias `A` (diagonal, joints only) the robot obeys `(M + A) a = tau + tau_ext`
//! in generalised coordinates (base centre-of-mass velocity and angular velocity, then the
//! joint rates), where `M` is the rigid links' mass matrix and `tau_ext` gathers gravity,
//! contacts and velocity-product terms. The engine integrates the links alone, `M a = tau' +
//! tau_ext`, so the links must receive `tau' = tau - A a`, zero on the base as a torque pair
//! is. `tau_ext` is estimated from the last physics step, `M a_prev - tau'_prev`: exact in free
//! motion up to its one-step lag, and where contacts stiffen the system (the joint moves more
//! than the free links) the estimate converges geometrically, as the contacts only add inertia.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

use super::{NUM_JOINTS, World};

/// Generalised coordinates: 6 of the base, 12 joints.
const N: usize = 6 + NUM_JOINTS;
type MassMatrix = SMatrix<f64, N, N>;
type Generalised = SVector<f64, N>;

/// What the model keeps from one physics step to the next.
#[derive(Debug, Clone, Copy)]
pub(super) struct RotorState {
    /// Generalised velocity at the start of the last step.
    velocity: Generalised,
    /// Joint torques the links received in it, N m.
    on_links: [f64; NUM_JOINTS],
}

fn v3(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// Joint torques as a generalised force (zero on the base).
fn on_joints(tau: impl IntoIterator<Item = f64>) -> Generalised {
    let mut g = Generalised::zeros();
    for (k, t) in tau.into_iter().take(NUM_JOINTS).enumerate() {
        g[6 + k] = t;
    }
    g
}

fn skew(r: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

impl World {
    /// The generalised velocity and mass matrix of the robot's links now (world frame).
    fn generalised(&self, axes: &[Vector; NUM_JOINTS]) -> (Generalised, MassMatrix) {
        let base = &self.state.bodies[self.base];
        let c0 = v3(base.center_of_mass());
        let mut velocity = Generalised::zeros();
        velocity
            .fixed_rows_mut::<3>(0)
            .copy_from(&v3(base.linvel()));
        velocity
            .fixed_rows_mut::<3>(3)
            .copy_from(&v3(base.angvel()));
        let anchors: [Vector3<f64>; NUM_JOINTS] = std::array::from_fn(|k| {
            let j = &self.joints[k];
            v3((*self.state.bodies[j.parent].position() * j.frame1).translation)
        });
        for (k, j) in self.joints.iter().enumerate() {
            let rel = self.state.bodies[j.child].angvel() - self.state.bodies[j.parent].angvel();
            velocity[6 + k] = f64::from(rel.dot(axes[k]));
        }
        let mut mass = MassMatrix::zeros();
        for (h, chain) in &self.chains {
            let rb = &self.state.bodies[*h];
            let mp = rb.mass_properties().local_mprops;
            let q = rb.position().rotation * mp.principal_inertia_local_frame;
            let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f64::from(q.w),
                f64::from(q.x),
                f64::from(q.y),
                f64::from(q.z),
            ))
            .to_rotation_matrix()
            .into_inner();
            let i = mp.principal_inertia();
            let inertia_w =
                r * Matrix3::from_diagonal(&Vector3::new(
                    f64::from(i.x),
                    f64::from(i.y),
                    f64::from(i.z),
                )) * r.transpose();
            let c = v3(rb.center_of_mass());
            // The body's centre-of-mass velocity and angular velocity from the generalised one.
            let mut jv = SMatrix::<f64, 3, N>::zeros();
            let mut jw = SMatrix::<f64, 3, N>::zeros();
            jv.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&Matrix3::identity());
            jv.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-skew(&(c - c0))));
            jw.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            for &k in chain {
                let axis = v3(axes[k]);
                jv.set_column(6 + k, &axis.cross(&(c - anchors[k])));
                jw.set_column(6 + k, &axis);
            }
            mass += f64::from(mp.mass()) * jv.transpose() * jv + jw.transpose() * inertia_w * jw;
        }
        (velocity, mass)
    }

    /// The external generalised torques of this step, measured by a trial step with the motor
    /// torques `tau` on the links and no rotors; the state is restored afterwards (the time
    /// included), so only the estimate remains.
    pub(super) fn trial_external(
        &mut self,
        tau: &[f32; NUM_JOINTS],
        axes: &[Vector; NUM_JOINTS],
    ) -> Generalised {
        let saved = self.state.clone();
        let (before, mass) = self.generalised(axes);
        self.apply_joint_torques(tau, axes);
        self.integrate();
        let axes_after: [Vector; NUM_JOINTS] =
            std::array::from_fn(|k| self.joint_state(&self.joints[k]).2);
        let (after, _) = self.generalised(&axes_after);
        self.state = saved;
        self.pipeline = PhysicsPipeline::new();
        mass * (after - before) / f64::from(self.config.dt_s) - on_joints(tau.map(f64::from))
    }

    /// The joint torques the links receive from motors producing `tau` (N m) through rotors
    /// of the configured inertia, and the model's memory updated. `external`: this step's
    /// external torques when known (else estimated from the last step).
    pub(super) fn rotor_torques(
        &mut self,
        tau: &[f32; NUM_JOINTS],
        axes: &[Vector; NUM_JOINTS],
        external: Option<Generalised>,
    ) -> [f32; NUM_JOINTS] {
        let (velocity, mass) = self.generalised(axes);
        let rotor: [f64; NUM_JOINTS] =
            std::array::from_fn(|k| f64::from(self.config.armature_kg_m2[k % 3]));
        let motor = on_joints(tau.map(f64::from));
        let external = match (external, &self.state.armature_prev) {
            (Some(e), _) => e,
            (None, Some(p)) => {
                let acc = (velocity - p.velocity) / f64::from(self.config.dt_s);
                mass * acc - on_joints(p.on_links)
            }
            // Without a trial step after a placement: at rest in equilibrium.
            (None, None) => -motor,
        };
        let mut with_rotors = mass;
        for k in 0..NUM_JOINTS {
            with_rotors[(6 + k, 6 + k)] += rotor[k];
        }
        let acc = with_rotors
            .cholesky()
            .map_or_else(Generalised::zeros, |c| c.solve(&(motor + external)));
        let on_links: [f64; NUM_JOINTS] =
            std::array::from_fn(|k| f64::from(tau[k]) - rotor[k] * acc[6 + k]);
        self.state.armature_prev = Some(RotorState { velocity, on_links });
        on_links.map(|t| t as f32)
    }
}
