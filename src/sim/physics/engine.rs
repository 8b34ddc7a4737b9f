//! MuJoCo through the C shim (`shim.c`, compiled by `build.rs`): the library is opened
//! with `dlopen` on first use, found at `GRASPD_MUJOCO_LIB`, else at the path the build
//! script fetched it to. Every MuJoCo struct is read inside the shim; this side sees ids,
//! numbers and an opaque handle.

use std::ffi::{CStr, CString, c_char, c_int};
use std::sync::OnceLock;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The MuJoCo release the build fetches and the shim is compiled against.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// What can go wrong with the physics engine.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum PhysicsError {
    /// This build has no MuJoCo shim (the build could not fetch the wheel).
    #[error(
        "this graspd was built without MuJoCo {MUJOCO_VERSION} (the build could not fetch it): \
         connect to PyPI and rebuild, or set GRASPD_MUJOCO_DIR to an unpacked mujoco=={MUJOCO_VERSION} \
         wheel's `mujoco/` folder and rebuild"
    )]
    NotBuilt,
    /// The library could not be opened.
    #[error(
        "cannot open MuJoCo {MUJOCO_VERSION} at {path}: {reason}. Get it with `python3 -m pip download \
         --no-deps --only-binary=:all: --python-version 3.11 --platform manylinux_2_28_x86_64 \
         mujoco=={MUJOCO_VERSION} -d DIR`, unzip the wheel and set GRASPD_MUJOCO_LIB to its \
         mujoco/libmujoco.so.{MUJOCO_VERSION}"
    )]
    Library {
        /// Where it was looked for.
        path: String,
        /// dlopen's reason.
        reason: String,
    },
    /// The generated scene did not load (a bug in the scene generator or a bad size).
    #[error("MuJoCo rejected the scene: {0}")]
    Scene(String),
    /// A name the scene should have is missing.
    #[error("the scene has no {kind} named `{name}`")]
    MissingName {
        /// body, joint, geom or actuator.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// The simulation diverged (non-finite accelerations) or MuJoCo raised an error.
    #[error("the physics diverged or failed: {0}")]
    Step(String),
}

mod ffi {
    use std::ffi::{c_char, c_double, c_int};

    #[repr(C)]
    pub struct GmjSim {
        _opaque: [u8; 0],
    }

    unsafe extern "C" {
        pub fn gmj_open(path: *const c_char, err: *mut c_char, errlen: c_int) -> c_int;
        pub fn gmj_version() -> *const c_char;
        pub fn gmj_header_version() -> c_int;
        pub fn gmj_load(xml: *const c_char, err: *mut c_char, errlen: c_int) -> *mut GmjSim;
        pub fn gmj_free(s: *mut GmjSim);
        pub fn gmj_id(s: *const GmjSim, kind: c_int, name: *const c_char) -> c_int;
        pub fn gmj_ngeom(s: *const GmjSim) -> c_int;
        pub fn gmj_geom_body(s: *const GmjSim, geom: c_int) -> c_int;
        pub fn gmj_joint_qposadr(s: *const GmjSim, joint: c_int) -> c_int;
        pub fn gmj_joint_dofadr(s: *const GmjSim, joint: c_int) -> c_int;
        pub fn gmj_body_mocapid(s: *const GmjSim, body: c_int) -> c_int;
        pub fn gmj_body_mass(s: *const GmjSim, body: c_int) -> c_double;
        pub fn gmj_timestep(s: *const GmjSim) -> c_double;
        pub fn gmj_time(s: *const GmjSim) -> c_double;
        pub fn gmj_step(s: *mut GmjSim, n: c_int, err: *mut c_char, errlen: c_int) -> c_int;
        pub fn gmj_forward(s: *mut GmjSim, err: *mut c_char, errlen: c_int) -> c_int;
        pub fn gmj_set_mocap(
            s: *mut GmjSim,
            mocap: c_int,
            pos: *const c_double,
            quat: *const c_double,
        );
        pub fn gmj_set_ctrl(s: *mut GmjSim, actuator: c_int, value: c_double);
        pub fn gmj_kinematics(s: *mut GmjSim);
        pub fn gmj_set_noslip(s: *mut GmjSim, iterations: c_int);
        pub fn gmj_add_time(s: *mut GmjSim, dt: c_double);
        pub fn gmj_body_pose(
            s: *const GmjSim,
            body: c_int,
            pos: *mut c_double,
            quat: *mut c_double,
        );
        pub fn gmj_qpos(s: *const GmjSim, adr: c_int) -> c_double;
        pub fn gmj_qvel(s: *const GmjSim, adr: c_int) -> c_double;
        pub fn gmj_set_qpos(s: *mut GmjSim, adr: c_int, v: c_double);
        pub fn gmj_set_qvel(s: *mut GmjSim, adr: c_int, v: c_double);
        pub fn gmj_ncon(s: *const GmjSim) -> c_int;
        pub fn gmj_contact(
            s: *const GmjSim,
            i: c_int,
            geoms: *mut c_int,
            pos: *mut c_double,
            normal: *mut c_double,
            force: *mut c_double,
        ) -> c_double;
    }
}

/// Where the library is looked for: `GRASPD_MUJOCO_LIB`, else the build's cache.
pub fn library_path() -> Option<String> {
    std::env::var("GRASPD_MUJOCO_LIB")
        .ok()
        .or_else(|| option_env!("GRASPD_MUJOCO_LIB_BUILT").map(str::to_string))
}

const ERR_LEN: usize = 512;
/// `gmj_open`'s answer in a build without MuJoCo (`shim_missing.c`).
const NOT_BUILT: c_int = 2;

fn message(buf: &[c_char]) -> String {
    // SAFETY: the shim always NUL-terminates (snprintf) within the buffer.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// Opens MuJoCo once per process; later calls return the first result.
pub fn open() -> Result<(), PhysicsError> {
    static OPENED: OnceLock<Result<(), PhysicsError>> = OnceLock::new();
    OPENED.get_or_init(open_library).clone()
}

fn open_library() -> Result<(), PhysicsError> {
    let Some(path) = library_path() else {
        return Err(PhysicsError::NotBuilt);
    };
    let c_path = CString::new(path.clone()).map_err(|_| PhysicsError::Library {
        path: path.clone(),
        reason: "the path holds a NUL byte".into(),
    })?;
    let mut err = [0 as c_char; ERR_LEN];
    // SAFETY: valid C string and buffer of the stated length.
    let rc = unsafe { ffi::gmj_open(c_path.as_ptr(), err.as_mut_ptr(), ERR_LEN as c_int) };
    if rc == NOT_BUILT {
        return Err(PhysicsError::NotBuilt);
    }
    if rc != 0 {
        return Err(PhysicsError::Library {
            path,
            reason: message(&err),
        });
    }
    // SAFETY: gmj_version returns a static string of the opened library.
    let version = unsafe { CStr::from_ptr(ffi::gmj_version()) }.to_string_lossy();
    // SAFETY: a plain function of the shim.
    let header = unsafe { ffi::gmj_header_version() };
    if version != MUJOCO_VERSION {
        return Err(PhysicsError::Library {
            path,
            reason: format!(
                "it is MuJoCo {version}, the shim was compiled against {header} ({MUJOCO_VERSION})"
            ),
        });
    }
    Ok(())
}

/// The ids the scene's named things have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A body.
    Body = 0,
    /// A joint.
    Joint = 1,
    /// A geom.
    Geom = 2,
    /// An actuator.
    Actuator = 3,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Body => "body",
            Kind::Joint => "joint",
            Kind::Geom => "geom",
            Kind::Actuator => "actuator",
        }
    }
}

/// One contact of the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The two geoms (`geoms[0]` pushes on `geoms[1]`).
    pub geoms: [i32; 2],
    /// Contact point (m, world).
    pub position: Vector3<f64>,
    /// Contact normal (unit, world), pointing from `geoms[0]` to `geoms[1]`.
    pub normal: Vector3<f64>,
    /// Force that `geoms[0]` exerts on `geoms[1]` (N, world); zero if inactive.
    pub force: Vector3<f64>,
    /// Signed distance (m), negative when penetrating.
    pub distance: f64,
}

/// A compiled model and its state.
pub struct Simulation {
    raw: *mut ffi::GmjSim,
}

// SAFETY: the handle is owned by this value alone; MuJoCo's model and data are plain
// memory that one thread at a time may use (Simulation is not Sync).
unsafe impl Send for Simulation {}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation").finish_non_exhaustive()
    }
}

impl Drop for Simulation {
    fn drop(&mut self) {
        // SAFETY: `raw` came from gmj_load and is freed once.
        unsafe { ffi::gmj_free(self.raw) }
    }
}

impl Simulation {
    /// Compiles an MJCF document (opens the library first if needed).
    pub fn from_xml(xml: &str) -> Result<Self, PhysicsError> {
        open()?;
        let doc = CString::new(xml).map_err(|_| PhysicsError::Scene("NUL byte in MJCF".into()))?;
        let mut err = [0 as c_char; ERR_LEN];
        // SAFETY: valid C string and buffer.
        let raw = unsafe { ffi::gmj_load(doc.as_ptr(), err.as_mut_ptr(), ERR_LEN as c_int) };
        if raw.is_null() {
            return Err(PhysicsError::Scene(message(&err)));
        }
        Ok(Simulation { raw })
    }

    /// The id of a named body, joint, geom or actuator.
    pub fn id(&self, kind: Kind, name: &str) -> Result<i32, PhysicsError> {
        let missing = || PhysicsError::MissingName {
            kind: kind.name(),
            name: name.into(),
        };
        let c = CString::new(name).map_err(|_| missing())?;
        // SAFETY: valid handle and C string.
        let id = unsafe { ffi::gmj_id(self.raw, kind as c_int, c.as_ptr()) };
        if id < 0 { Err(missing()) } else { Ok(id) }
    }

    /// Number of geoms.
    pub fn geom_count(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_ngeom(self.raw) }.max(0) as usize
    }

    /// The body a geom belongs to (`geom` must be a valid id).
    pub fn geom_body(&self, geom: i32) -> i32 {
        // SAFETY: valid handle; ids come from this model.
        unsafe { ffi::gmj_geom_body(self.raw, geom) }
    }

    /// Address of a joint's first position coordinate.
    pub fn joint_qpos_address(&self, joint: i32) -> i32 {
        // SAFETY: valid handle and id.
        unsafe { ffi::gmj_joint_qposadr(self.raw, joint) }
    }

    /// Address of a joint's first velocity coordinate.
    pub fn joint_dof_address(&self, joint: i32) -> i32 {
        // SAFETY: valid handle and id.
        unsafe { ffi::gmj_joint_dofadr(self.raw, joint) }
    }

    /// Mocap index of a body (−1 if it is not a mocap body).
    pub fn mocap_id(&self, body: i32) -> i32 {
        // SAFETY: valid handle and id.
        unsafe { ffi::gmj_body_mocapid(self.raw, body) }
    }

    /// Mass of a body (kg).
    pub fn body_mass(&self, body: i32) -> f64 {
        // SAFETY: valid handle and id.
        unsafe { ffi::gmj_body_mass(self.raw, body) }
    }

    /// The model's time step (s).
    pub fn timestep(&self) -> f64 {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_timestep(self.raw) }
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_time(self.raw) }
    }

    /// Advances `n` steps. No allocation on success.
    pub fn step(&mut self, n: u32) -> Result<(), PhysicsError> {
        let mut err = [0 as c_char; ERR_LEN];
        let n = n.min(i32::MAX as u32) as c_int;
        // SAFETY: valid handle and buffer.
        let rc = unsafe { ffi::gmj_step(self.raw, n, err.as_mut_ptr(), ERR_LEN as c_int) };
        if rc == 0 {
            Ok(())
        } else {
            Err(PhysicsError::Step(message(&err)))
        }
    }

    /// Recomputes positions and contacts for the current state.
    pub fn forward(&mut self) -> Result<(), PhysicsError> {
        let mut err = [0 as c_char; ERR_LEN];
        // SAFETY: valid handle and buffer.
        let rc = unsafe { ffi::gmj_forward(self.raw, err.as_mut_ptr(), ERR_LEN as c_int) };
        if rc == 0 {
            Ok(())
        } else {
            Err(PhysicsError::Step(message(&err)))
        }
    }

    /// Sets a mocap body's pose (world).
    pub fn set_mocap(&mut self, mocap: i32, p: &Vector3<f64>, q: &UnitQuaternion<f64>) {
        let pos = [p.x, p.y, p.z];
        let quat = [q.w, q.i, q.j, q.k];
        // SAFETY: valid handle; `mocap` comes from mocap_id; arrays of 3 and 4.
        unsafe { ffi::gmj_set_mocap(self.raw, mocap, pos.as_ptr(), quat.as_ptr()) }
    }

    /// Recomputes the body poses for the current positions (no forces, no contacts).
    pub fn kinematics(&mut self) {
        // SAFETY: valid handle; mj_kinematics raises no errors.
        unsafe { ffi::gmj_kinematics(self.raw) }
    }

    /// Sets the noslip solver's iterations (0: off).
    pub fn set_noslip_iterations(&mut self, iterations: u32) {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_set_noslip(self.raw, iterations.min(1000) as c_int) }
    }

    /// Advances the simulated time without stepping.
    pub fn add_time(&mut self, dt: f64) {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_add_time(self.raw, dt) }
    }

    /// Sets an actuator's control.
    pub fn set_ctrl(&mut self, actuator: i32, value: f64) {
        // SAFETY: valid handle and id.
        unsafe { ffi::gmj_set_ctrl(self.raw, actuator, value) }
    }

    /// A body's world pose.
    pub fn body_pose(&self, body: i32) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let mut pos = [0.0; 3];
        let mut quat = [1.0, 0.0, 0.0, 0.0];
        // SAFETY: valid handle and id; arrays of 3 and 4.
        unsafe { ffi::gmj_body_pose(self.raw, body, pos.as_mut_ptr(), quat.as_mut_ptr()) };
        (
            Vector3::from(pos),
            UnitQuaternion::new_normalize(Quaternion::new(quat[0], quat[1], quat[2], quat[3])),
        )
    }

    /// Position coordinate at `adr`.
    pub fn qpos(&self, adr: i32) -> f64 {
        // SAFETY: valid handle; addresses come from this model.
        unsafe { ffi::gmj_qpos(self.raw, adr) }
    }

    /// Velocity coordinate at `adr`.
    pub fn qvel(&self, adr: i32) -> f64 {
        // SAFETY: valid handle; addresses come from this model.
        unsafe { ffi::gmj_qvel(self.raw, adr) }
    }

    /// Sets the position coordinate at `adr`.
    pub fn set_qpos(&mut self, adr: i32, v: f64) {
        // SAFETY: valid handle; addresses come from this model.
        unsafe { ffi::gmj_set_qpos(self.raw, adr, v) }
    }

    /// Sets the velocity coordinate at `adr`.
    pub fn set_qvel(&mut self, adr: i32, v: f64) {
        // SAFETY: valid handle; addresses come from this model.
        unsafe { ffi::gmj_set_qvel(self.raw, adr, v) }
    }

    /// Number of contacts of the last step.
    pub fn contact_count(&self) -> usize {
        // SAFETY: valid handle.
        unsafe { ffi::gmj_ncon(self.raw) }.max(0) as usize
    }

    /// Contact `i` (< [`Simulation::contact_count`]).
    pub fn contact(&self, i: usize) -> Contact {
        let mut geoms = [-1 as c_int; 2];
        let mut pos = [0.0; 3];
        let mut normal = [0.0; 3];
        let mut force = [0.0; 3];
        // SAFETY: valid handle; `i` below ncon (callers iterate contact_count); arrays sized.
        let distance = unsafe {
            ffi::gmj_contact(
                self.raw,
                i as c_int,
                geoms.as_mut_ptr(),
                pos.as_mut_ptr(),
                normal.as_mut_ptr(),
                force.as_mut_ptr(),
            )
        };
        Contact {
            geoms,
            position: Vector3::from(pos),
            normal: Vector3::from(normal),
            force: Vector3::from(force),
            distance,
        }
    }
}
