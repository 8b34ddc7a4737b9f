//! Allocation-free kernels: forward kinematics, Jacobian, CRBA, RNEA, energies.
//!
//! Everything is expressed in base-frame (`panda_link0`) coordinates, so the
//! world orientation of each link's inertia is computed once per `q` and shared
//! by CRBA, RNEA and the gravity term. Indexing: link 0 is the base, link i
//! (1..=7) is moved by joint i, whose axis `z_i` is the third column of link
//! i's orientation and passes through its origin `p_i`. Arrays of joint-wise
//! quantities are 0-based (`[i - 1]` for joint i).
//!
//! Only fixed-size nalgebra types (`Matrix3`, `Vector3`, `SMatrix`) and arrays
//! of them live here: no call allocates.

use nalgebra::{Matrix3, Vector3};

use super::urdf::ChainParams;
use super::{DOF, Jacobian, JointVector, MassMatrix};

/// Number of link frames, base included.
const LINKS: usize = DOF + 1;

/// World pose of every link frame for one `q`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kinematics {
    /// Orientation of link i in the base frame (index 0 = base).
    pub rot: [Matrix3<f64>; LINKS],
    /// Origin of link i in the base frame (m).
    pub pos: [Vector3<f64>; LINKS],
}

impl Kinematics {
    /// Axis of joint `j` (0-based) in base coordinates.
    #[inline]
    pub fn axis(&self, j: usize) -> Vector3<f64> {
        self.rot[j + 1].column(2).into_owned()
    }
}

/// Mass properties of the moving links in base coordinates for one `q`.
#[derive(Debug, Clone, Copy)]
pub(super) struct WorldBodies {
    /// Mass of link j + 1 (kg).
    pub mass: [f64; DOF],
    /// Centre of mass of link j + 1 (m).
    pub com: [Vector3<f64>; DOF],
    /// Rotational inertia of link j + 1 about its centre of mass, base axes (kg m²).
    pub inertia: [Matrix3<f64>; DOF],
}

/// Forward kinematics: `R_i = R_{i−1} R_tree,i Rz(q_i)`, `p_i = p_{i−1} + R_{i−1} t_tree,i`.
pub(super) fn forward_kinematics(p: &ChainParams, q: &JointVector) -> Kinematics {
    let mut rot = [Matrix3::identity(); LINKS];
    let mut pos = [Vector3::zeros(); LINKS];
    for i in 0..DOF {
        let (s, c) = q[i].sin_cos();
        let parent = rot[i];
        pos[i + 1] = pos[i] + parent * p.tree_pos[i];
        let r = parent * p.tree_rot[i];
        // r · Rz(q): the first two columns turn by q, the third (the axis) stays.
        let x = r.column(0) * c + r.column(1) * s;
        let y = r.column(1) * c - r.column(0) * s;
        let mut out = r;
        out.set_column(0, &x);
        out.set_column(1, &y);
        rot[i + 1] = out;
    }
    Kinematics { rot, pos }
}

/// Link masses, centres and inertias in base coordinates (`I_w = R I Rᵀ`).
pub(super) fn world_bodies(p: &ChainParams, kin: &Kinematics) -> WorldBodies {
    let mut out = WorldBodies {
        mass: [0.0; DOF],
        com: [Vector3::zeros(); DOF],
        inertia: [Matrix3::zeros(); DOF],
    };
    for j in 0..DOF {
        let r = &kin.rot[j + 1];
        let b = &p.bodies[j];
        out.mass[j] = b.mass;
        out.com[j] = kin.pos[j + 1] + r * b.com;
        out.inertia[j] = r * b.inertia * r.transpose();
    }
    out
}

/// Pose (rotation, origin) of frame `f` in base coordinates.
#[inline]
pub(super) fn frame_pose(
    p: &ChainParams,
    kin: &Kinematics,
    f: usize,
) -> (Matrix3<f64>, Vector3<f64>) {
    let k = p.frame_anchor[f];
    let r = kin.rot[k];
    (r * p.frame_rot[f], kin.pos[k] + r * p.frame_pos[f])
}

/// Geometric Jacobian of the point `point`, fixed to link `anchor`:
/// column j = `[z_j × (point − p_j); z_j]` for the joints that move the anchor, 0 after.
pub(super) fn jacobian(kin: &Kinematics, anchor: usize, point: &Vector3<f64>) -> Jacobian {
    let mut jac = Jacobian::zeros();
    for j in 0..anchor.min(DOF) {
        let z = kin.axis(j);
        let lin = z.cross(&(point - kin.pos[j + 1]));
        jac.fixed_view_mut::<3, 1>(0, j).copy_from(&lin);
        jac.fixed_view_mut::<3, 1>(3, j).copy_from(&z);
    }
    jac
}

/// Mass matrix by the composite-rigid-body algorithm.
///
/// The composite of links j..7 about the base origin has mass `m_j^c`, first
/// moment `h_j = Σ m c` and rotational inertia `Ī_j = Σ (I_c + m([c]ₓᵀ[c]ₓ))`.
/// Joint j's motion subspace at the origin is `S_j = (z_j, p_j × z_j)`; the
/// spatial force `F_j = I_j^c S_j = (Ī_j z + h_j × v, m_j^c v − h_j × z)` and
/// `M_ij = S_iᵀ F_j` for i ≤ j (symmetric).
pub(super) fn mass_matrix(kin: &Kinematics, bodies: &WorldBodies) -> MassMatrix {
    let mut z = [Vector3::zeros(); DOF];
    let mut v = [Vector3::zeros(); DOF];
    for j in 0..DOF {
        z[j] = kin.axis(j);
        v[j] = kin.pos[j + 1].cross(&z[j]);
    }
    let mut m = MassMatrix::zeros();
    let mut mass = 0.0;
    let mut first = Vector3::zeros();
    let mut inertia = Matrix3::zeros();
    for j in (0..DOF).rev() {
        let (mj, c) = (bodies.mass[j], bodies.com[j]);
        mass += mj;
        first += c * mj;
        inertia += bodies.inertia[j]
            + (Matrix3::from_diagonal_element(c.dot(&c)) - c * c.transpose()) * mj;
        let h_ang = inertia * z[j] + first.cross(&v[j]);
        let h_lin = v[j] * mass - first.cross(&z[j]);
        for i in 0..=j {
            let mij = z[i].dot(&h_ang) + v[i].dot(&h_lin);
            m[(i, j)] = mij;
            m[(j, i)] = mij;
        }
    }
    m
}

/// Gravity torques `G_j = z_jᵀ ((h_j − m_j^c p_j) × (−g))` from the composites of links j..7.
pub(super) fn gravity(kin: &Kinematics, bodies: &WorldBodies, g: &Vector3<f64>) -> JointVector {
    let mut out = JointVector::zeros();
    let mut mass = 0.0;
    let mut first = Vector3::zeros();
    for j in (0..DOF).rev() {
        mass += bodies.mass[j];
        first += bodies.com[j] * bodies.mass[j];
        out[j] = kin
            .axis(j)
            .dot(&(first - kin.pos[j + 1] * mass).cross(&(-g)));
    }
    out
}

/// Recursive Newton–Euler: `τ = M q̈ + C q̇ − (terms of the base acceleration a0)`.
///
/// With `a0 = −g` (the base accelerates upwards instead of gravity pulling down)
/// this is the full inverse dynamics `M q̈ + C q̇ + G`; with `a0 = 0`, `q̈ = 0` it
/// is the Coriolis/centrifugal vector `C(q, q̇) q̇`.
///
/// Forward pass (base coordinates, `d = p_i − p_{i−1}`, `r_i = c_i − p_i`):
/// `a_i = a_{i−1} + α_{i−1} × d + ω_{i−1} × (ω_{i−1} × d)`,
/// `ω_i = ω_{i−1} + z_i q̇_i`, `α_i = α_{i−1} + z_i q̈_i + ω_{i−1} × z_i q̇_i`,
/// `a_ci = a_i + α_i × r_i + ω_i × (ω_i × r_i)`,
/// `F_i = m_i a_ci`, `N_i = I_i α_i + ω_i × I_i ω_i`.
/// Backward pass (moments about the base origin):
/// `f_i = F_i + f_{i+1}`, `n_i = N_i + c_i × F_i + n_{i+1}`, `τ_i = z_iᵀ (n_i − p_i × f_i)`.
pub(super) fn rnea(
    kin: &Kinematics,
    bodies: &WorldBodies,
    qd: &JointVector,
    qdd: &JointVector,
    a0: &Vector3<f64>,
) -> JointVector {
    let mut force = [Vector3::zeros(); DOF];
    let mut moment = [Vector3::zeros(); DOF];
    let mut omega = Vector3::zeros();
    let mut alpha = Vector3::zeros();
    let mut acc = *a0;
    for i in 0..DOF {
        let d = kin.pos[i + 1] - kin.pos[i];
        acc += alpha.cross(&d) + omega.cross(&omega.cross(&d));
        let z = kin.axis(i);
        let zqd = z * qd[i];
        alpha += z * qdd[i] + omega.cross(&zqd);
        omega += zqd;
        let r = bodies.com[i] - kin.pos[i + 1];
        let acc_c = acc + alpha.cross(&r) + omega.cross(&omega.cross(&r));
        let f = acc_c * bodies.mass[i];
        let inertia = &bodies.inertia[i];
        let n = inertia * alpha + omega.cross(&(inertia * omega));
        force[i] = f;
        moment[i] = n + bodies.com[i].cross(&f);
    }
    let mut tau = JointVector::zeros();
    let mut f = Vector3::zeros();
    let mut n = Vector3::zeros();
    for i in (0..DOF).rev() {
        f += force[i];
        n += moment[i];
        tau[i] = kin.axis(i).dot(&(n - kin.pos[i + 1].cross(&f)));
    }
    tau
}

/// Kinetic energy `Σ ½ m_i |v_ci|² + ½ ω_iᵀ I_i ω_i` from the link velocities
/// (computed directly, not from M, so tests can compare it with `½ q̇ᵀ M q̇`).
pub(super) fn kinetic_energy(kin: &Kinematics, bodies: &WorldBodies, qd: &JointVector) -> f64 {
    let mut omega = Vector3::zeros();
    let mut vel = Vector3::zeros();
    let mut energy = 0.0;
    for i in 0..DOF {
        let d = kin.pos[i + 1] - kin.pos[i];
        vel += omega.cross(&d);
        omega += kin.axis(i) * qd[i];
        let r = bodies.com[i] - kin.pos[i + 1];
        let vc = vel + omega.cross(&r);
        energy += 0.5 * (bodies.mass[i] * vc.dot(&vc) + omega.dot(&(bodies.inertia[i] * omega)));
    }
    energy
}

/// Potential energy `Σ −m_i gᵀ c_i` of the moving links (zero at the base origin).
pub(super) fn potential_energy(bodies: &WorldBodies, g: &Vector3<f64>) -> f64 {
    (0..DOF)
        .map(|i| -bodies.mass[i] * g.dot(&bodies.com[i]))
        .sum()
}
