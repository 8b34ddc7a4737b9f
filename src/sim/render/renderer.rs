//! Ray-cast renderer of the simulated [`World`] through a calibrated camera.
//!
//! Every pixel centre `(i + ½, j + ½)` is undistorted once, at construction, into a unit
//! ray `d` in the base frame (the inverse of the OpenCV model in
//! [`CameraModel`], so rendered images carry the configured lens distortion). A frame is
//! then:
//!
//! 1. the background (room, floor, table top, belt box) from a per-camera cache; the
//!    belt top's cleats are shifted by the belt's `travel` each frame;
//! 2. soft contact shadows under each object on the table and the belt;
//! 3. the objects, ray-cast only inside the screen rectangle of their bounding box, with a
//!    depth test: sphere (orange), cylinder + cone shoulder + neck (bottle), and a
//!    hemispherical shell (bowl, a constructive solid: `(outer ball ∩ {z ≤ rim}) \ inner ball`);
//! 4. shading `c = albedo·(a + (1 − a)·max(0, n·l))·I` (+ a Blinn highlight on the bottle)
//!    with `a = 0.35`, some procedural texture, and per-pixel noise: a triangular
//!    approximation of a Gaussian (std `noise_std`, 0–255 scale) from a hash of
//!    (seed, frame, pixel), so a frame is bit-identical for the same seed.
//!
//! Optionally it writes an id image (0 = background, `k + 1` = object `k`) from which
//! exact visible-extent boxes are derived (see [`boxes_from_ids`]).

use nalgebra::{UnitQuaternion, Vector2, Vector3};

use crate::object::ObjectClass;
use crate::sim::world::{PartShape, RobotPart, SimObject, World};
use crate::vision::bbox::BoundingBox;
use crate::vision::camera::CameraModel;
use crate::vision::frame::ImageFrame;

type V3 = Vector3<f32>;

/// Options of one rendered frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Standard deviation of the per-pixel noise (0–255 scale).
    pub noise_std: f32,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            noise_std: 2.0,
            seed: 1,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Surface {
    Room,
    Floor,
    Table,
    BeltTop,
    BeltSide,
}

/// A cached background pixel: geometry and texture only; colour and light are applied
/// per frame, so scenes that differ only in colours or light share the cache.
#[derive(Debug, Clone, Copy)]
struct BgPixel {
    surface: Surface,
    /// Face of the belt box side (0–3: −u, +u, −v, +v); unused elsewhere.
    face: u8,
    /// Texture (and for the room, gradient) factor.
    tex: f32,
    /// Distance along the ray (m).
    t: f32,
    /// Hit point x, y (m, base) for the table and floor; belt coordinates (along,
    /// across) for the belt top.
    hx: f32,
    hy: f32,
}

/// The geometry the background cache depends on.
#[derive(Debug, Clone, PartialEq)]
struct BgKey {
    table: ([f64; 2], [f64; 2], f64),
    belt: Option<([f64; 3], f64, f64, f64)>,
}

/// Renders frames of one camera.
#[derive(Debug, Clone)]
pub struct SimRenderer {
    model: CameraModel,
    width: usize,
    height: usize,
    origin: V3,
    rays: Vec<[f32; 3]>,
    /// Largest undistorted radius `|(x', y')|` seen at the image border (for safe rects).
    max_radius: f64,
    bg_key: Option<BgKey>,
    bg: Vec<BgPixel>,
    depth: Vec<f32>,
}

/// Mixes bits (SplitMix64's finalizer).
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a 3-D lattice cell → [0, 1).
#[inline]
fn cell_noise(x: f32, y: f32, z: f32, scale: f32) -> f32 {
    let k = |v: f32| (v * scale).floor() as i64 as u64;
    let h = mix(k(x) ^ k(y).wrapping_mul(0x9e37_79b9) ^ k(z).wrapping_mul(0x85eb_ca6b));
    (h >> 40) as f32 / (1u64 << 24) as f32
}

#[inline]
fn to_u8(v: f32) -> u8 {
    (v * 255.0).clamp(0.0, 255.0) as u8
}

#[inline]
fn rgb_u8(c: [f32; 3], f: f32) -> [u8; 3] {
    [to_u8(c[0] * f), to_u8(c[1] * f), to_u8(c[2] * f)]
}

/// Sorted real roots of `a t² + b t + c`.
#[inline]
fn roots(a: f32, b: f32, c: f32) -> Option<(f32, f32)> {
    if a.abs() < 1e-12 {
        if b.abs() < 1e-12 {
            return None;
        }
        let t = -c / b;
        return Some((t, t));
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    // Numerically stable form.
    let q = -0.5 * (b + b.signum() * s);
    let (t1, t2) = if q.abs() < 1e-20 {
        (-b / (2.0 * a), -b / (2.0 * a))
    } else {
        (q / a, c / q)
    };
    Some(if t1 <= t2 { (t1, t2) } else { (t2, t1) })
}

/// A hit on an object: distance, normal and local position (object frame).
#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f32,
    normal: V3,
    local: V3,
    part: Part,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Skin,
    Label,
    Cap,
    Inside,
    Rim,
}

/// Slab `z ∈ [lo, hi]` along the ray: parameter interval.
#[inline]
fn slab(oz: f32, dz: f32, lo: f32, hi: f32) -> Option<(f32, f32)> {
    if dz.abs() < 1e-12 {
        return (oz >= lo && oz <= hi).then_some((f32::NEG_INFINITY, f32::INFINITY));
    }
    let (a, b) = ((lo - oz) / dz, (hi - oz) / dz);
    Some(if a <= b { (a, b) } else { (b, a) })
}

/// Entry of a ray into the convex solid `{ f(p) ≤ 0 } ∩ { lo ≤ z ≤ hi }` where `f` along
/// the ray is `A t² + B t + C` (a quadric of revolution about z). Returns `(t, on_cap)`.
#[inline]
fn convex_entry(o: &V3, d: &V3, quad: (f32, f32, f32), lo: f32, hi: f32) -> Option<(f32, bool)> {
    let (s1, s2) = slab(o.z, d.z, lo, hi)?;
    let (a, b, c) = quad;
    let f = |t: f32| (a * t + b) * t + c;
    if s1.is_finite() && s1 > 0.0 && f(s1) <= 0.0 {
        return (s1 <= s2).then_some((s1, true));
    }
    let (r1, r2) = roots(a, b, c)?;
    for r in [r1, r2] {
        if r > 1e-6 && r >= s1 && r <= s2 && 2.0 * a * r + b < 0.0 {
            return Some((r, false));
        }
    }
    None
}

fn intersect_orange(o: &V3, d: &V3, size: &[f64; 3]) -> Option<Hit> {
    let r = (size[0] / 2.0) as f32;
    let b = o.dot(d);
    let c = o.norm_squared() - r * r;
    let (t1, t2) = roots(d.norm_squared(), 2.0 * b, c)?;
    let t = if t1 > 1e-6 {
        t1
    } else if t2 > 1e-6 {
        t2
    } else {
        return None;
    };
    let p = o + d * t;
    Some(Hit {
        t,
        normal: p / r,
        local: p,
        part: Part::Skin,
    })
}

fn intersect_bottle(o: &V3, d: &V3, size: &[f64; 3]) -> Option<Hit> {
    let r = (size[0] / 2.0) as f32;
    let h = size[2] as f32;
    let z0 = -h / 2.0;
    let z1 = z0 + 0.62 * h;
    let z2 = z0 + 0.80 * h;
    let z3 = h / 2.0;
    let rn = 0.38 * r;
    let cyl = |radius: f32| {
        (
            d.x * d.x + d.y * d.y,
            2.0 * (o.x * d.x + o.y * d.y),
            o.x * o.x + o.y * o.y - radius * radius,
        )
    };
    // Cone: x² + y² = (ka + kb z)², radius R at z1 and rn at z2.
    let kb = (rn - r) / (z2 - z1);
    let ka = r - kb * z1;
    let (ez, oz) = (kb * d.z, ka + kb * o.z);
    let cone = (
        d.x * d.x + d.y * d.y - ez * ez,
        2.0 * (o.x * d.x + o.y * d.y - oz * ez),
        o.x * o.x + o.y * o.y - oz * oz,
    );
    let mut best: Option<Hit> = None;
    let mut consider = |entry: Option<(f32, bool)>, which: u8| {
        let Some((t, cap)) = entry else { return };
        if best.is_some_and(|b| b.t <= t) {
            return;
        }
        let p = o + d * t;
        let normal = if cap {
            V3::new(0.0, 0.0, if d.z < 0.0 { 1.0 } else { -1.0 })
        } else {
            match which {
                1 => V3::new(p.x, p.y, -kb * (ka + kb * p.z)),
                _ => V3::new(p.x, p.y, 0.0),
            }
        }
        .try_normalize(1e-12)
        .unwrap_or(V3::z());
        let part = match which {
            0 if p.z > z0 + 0.25 * h && p.z < z0 + 0.50 * h => Part::Label,
            2 if p.z > z3 - 0.07 * h => Part::Cap,
            _ => Part::Skin,
        };
        best = Some(Hit {
            t,
            normal,
            local: p,
            part,
        });
    };
    consider(convex_entry(o, d, cyl(r), z0, z1), 0);
    consider(convex_entry(o, d, cone, z1, z2), 1);
    consider(convex_entry(o, d, cyl(rn), z2, z3), 2);
    best
}

fn intersect_bowl(o: &V3, d: &V3, size: &[f64; 3]) -> Option<Hit> {
    let r_out = (size[0] / 2.0) as f32;
    let h = size[2] as f32;
    let r_in = 0.9 * r_out;
    // Scaled space: the rim plane at z' = 0, the bowl a lower hemisphere of radius r_out.
    let s = r_out / h;
    let zr = h / 2.0;
    let os = V3::new(o.x, o.y, (o.z - zr) * s);
    let ds = V3::new(d.x, d.y, d.z * s);
    let ball = |radius: f32| {
        roots(
            ds.norm_squared(),
            2.0 * os.dot(&ds),
            os.norm_squared() - radius * radius,
        )
    };
    let (a1, a2) = ball(r_out)?;
    // Half-space z' ≤ 0.
    let (h1, h2) = if ds.z.abs() < 1e-12 {
        if os.z <= 0.0 {
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            return None;
        }
    } else {
        let t0 = -os.z / ds.z;
        if ds.z > 0.0 {
            (f32::NEG_INFINITY, t0)
        } else {
            (t0, f32::INFINITY)
        }
    };
    let (i1, i2) = (a1.max(h1), a2.min(h2));
    if i1 > i2 {
        return None;
    }
    // Which surface bounds the solid at parameter t, and the solid's entry.
    let (mut t, mut part) = (i1, if a1 >= h1 { Part::Skin } else { Part::Rim });
    if let Some((b1, b2)) = ball(r_in)
        && b1 <= t
        && b2 > t
    {
        // Entry falls inside the inner ball: the solid starts where the ray leaves it.
        if b2 >= i2 {
            return None;
        }
        t = b2;
        part = Part::Inside;
    }
    if t <= 1e-6 {
        return None;
    }
    let ps = os + ds * t;
    let n_scaled = match part {
        Part::Rim => V3::z(),
        Part::Inside => -ps,
        _ => ps,
    };
    // Gradient back to object space: scale the z component by s.
    let normal = V3::new(n_scaled.x, n_scaled.y, n_scaled.z * s)
        .try_normalize(1e-12)
        .unwrap_or(V3::z());
    Some(Hit {
        t,
        normal,
        local: o + d * t,
        part,
    })
}

/// Ray against an object in its own frame.
fn intersect(class: ObjectClass, o: &V3, d: &V3, size: &[f64; 3]) -> Option<Hit> {
    match class {
        ObjectClass::Orange => intersect_orange(o, d, size),
        ObjectClass::Bottle => intersect_bottle(o, d, size),
        ObjectClass::Bowl => intersect_bowl(o, d, size),
    }
}

/// Pixel boxes of the visible part of each object from an id image
/// (0 = background, `k + 1` = object `k`); `None` for objects not seen.
pub fn boxes_from_ids(
    ids: &[u8],
    width: usize,
    objects: usize,
) -> Vec<Option<(BoundingBox, usize)>> {
    let mut ext = vec![(usize::MAX, usize::MAX, 0usize, 0usize, 0usize); objects];
    if width == 0 {
        return vec![None; objects];
    }
    for (i, &id) in ids.iter().enumerate() {
        if id == 0 || usize::from(id) > objects {
            continue;
        }
        let e = &mut ext[usize::from(id) - 1];
        let (x, y) = (i % width, i / width);
        e.0 = e.0.min(x);
        e.1 = e.1.min(y);
        e.2 = e.2.max(x);
        e.3 = e.3.max(y);
        e.4 += 1;
    }
    ext.into_iter()
        .map(|(x0, y0, x1, y1, n)| {
            (n > 0).then(|| {
                (
                    BoundingBox::new(x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64),
                    n,
                )
            })
        })
        .collect()
}

impl SimRenderer {
    /// Precomputes the ray of every pixel of `model`.
    pub fn new(model: &CameraModel) -> Self {
        let (w, h) = (
            model.intrinsics.width as usize,
            model.intrinsics.height as usize,
        );
        let r = model.rotation_matrix().cast::<f32>();
        let mut rays = Vec::with_capacity(w * h);
        let mut max_radius: f64 = 0.0;
        let mut guess = None;
        for j in 0..h {
            for i in 0..w {
                if i == 0 {
                    guess = None;
                }
                let px = Vector2::new(i as f64 + 0.5, j as f64 + 0.5);
                // Warm start from the neighbour: one or two Newton steps per pixel.
                match model.undistort_from(&px, guess) {
                    Ok(n) => {
                        guess = Some(n);
                        if i == 0 || j == 0 || i == w - 1 || j == h - 1 {
                            max_radius = max_radius.max(n.norm());
                        }
                        let d = (r * V3::new(n.x as f32, n.y as f32, 1.0)).normalize();
                        rays.push([d.x, d.y, d.z]);
                    }
                    Err(_) => rays.push([f32::NAN; 3]),
                }
            }
        }
        SimRenderer {
            model: model.clone(),
            width: w,
            height: h,
            origin: model.position.cast::<f32>(),
            rays,
            max_radius,
            bg_key: None,
            bg: Vec::new(),
            depth: vec![f32::INFINITY; w * h],
        }
    }

    /// The camera this renderer draws for.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    fn build_background(&mut self, world: &World) {
        let table = &world.table;
        let key = BgKey {
            table: (table.centre, table.size, table.height),
            belt: world
                .belt
                .as_ref()
                .map(|b| (b.centre, b.length, b.width, b.yaw)),
        };
        if self.bg_key.as_ref() == Some(&key) {
            return;
        }
        let o = self.origin;
        let th = table.height as f32;
        let belt = world.belt.as_ref().map(|b| {
            let (s, c) = (b.yaw as f32).sin_cos();
            (
                b,
                V3::new(b.centre[0] as f32, b.centre[1] as f32, b.centre[2] as f32),
                c,
                s,
            )
        });
        self.bg = self
            .rays
            .iter()
            .map(|ray| {
                let d = V3::new(ray[0], ray[1], ray[2]);
                let mut px = BgPixel {
                    surface: Surface::Room,
                    face: 0,
                    tex: 0.75 + 0.25 * d.z.abs(),
                    t: 1e3,
                    hx: 0.0,
                    hy: 0.0,
                };
                if d.x.is_nan() {
                    px.tex = 0.0;
                    return px;
                }
                // Floor 0.75 m below the table.
                if d.z < -1e-6 {
                    let t = (th - 0.75 - o.z) / d.z;
                    if t > 0.0 {
                        let p = o + d * t;
                        px = BgPixel {
                            surface: Surface::Floor,
                            face: 0,
                            tex: 0.9 + 0.1 * cell_noise(p.x, p.y, 0.0, 8.0),
                            t,
                            hx: p.x,
                            hy: p.y,
                        };
                    }
                }
                // Table top.
                if d.z < -1e-6 && o.z > th {
                    let t = (th - o.z) / d.z;
                    let p = o + d * t;
                    let inside = (p.x - table.centre[0] as f32).abs() <= table.size[0] as f32 / 2.0
                        && (p.y - table.centre[1] as f32).abs() <= table.size[1] as f32 / 2.0;
                    if t > 0.0 && t < px.t && inside {
                        px = BgPixel {
                            surface: Surface::Table,
                            face: 0,
                            tex: 0.96
                                + 0.04 * (p.x * 90.0 + 3.0 * cell_noise(p.x, p.y, 0.0, 6.0)).sin()
                                + 0.03 * cell_noise(p.x, p.y, 0.0, 150.0),
                            t,
                            hx: p.x,
                            hy: p.y,
                        };
                    }
                }
                // Belt: a box from the table to the belt's top surface.
                if let Some((b, c, cos, sin)) = belt {
                    // Belt frame: u along travel, v across, z up.
                    let rel = o - c;
                    let ou = V3::new(rel.x * cos + rel.y * sin, -rel.x * sin + rel.y * cos, rel.z);
                    let du = V3::new(d.x * cos + d.y * sin, -d.x * sin + d.y * cos, d.z);
                    let half = V3::new(b.length as f32 / 2.0, b.width as f32 / 2.0, 0.0);
                    let zlo = th - c.z;
                    let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
                    let mut axis = 0;
                    for (k, (lo, hi)) in [(-half.x, half.x), (-half.y, half.y), (zlo, 0.0)]
                        .into_iter()
                        .enumerate()
                    {
                        if let Some((a, bb)) = slab(ou[k], du[k], lo, hi) {
                            if a > t0 {
                                t0 = a;
                                axis = k;
                            }
                            t1 = t1.min(bb);
                        } else {
                            t0 = f32::INFINITY;
                        }
                    }
                    if t0 <= t1 && t0 > 0.0 && t0 < px.t {
                        let p = ou + du * t0;
                        px = if axis == 2 {
                            BgPixel {
                                surface: Surface::BeltTop,
                                face: 0,
                                tex: 1.0,
                                t: t0,
                                // Belt coordinates: along (moves the cleats), across.
                                hx: p.x,
                                hy: p.y,
                            }
                        } else {
                            // The face the ray enters: against the ray's direction.
                            let face = if axis == 0 {
                                u8::from(du.x < 0.0)
                            } else {
                                2 + u8::from(du.y < 0.0)
                            };
                            BgPixel {
                                surface: Surface::BeltSide,
                                face,
                                tex: 1.0,
                                t: t0,
                                hx: 0.0,
                                hy: 0.0,
                            }
                        };
                    }
                }
                px
            })
            .collect();
        self.bg_key = Some(key);
    }

    /// Colour (0–1) × light of each background surface for this frame's world:
    /// `[room, floor, table, belt top, belt side −u, +u, −v, +v]`.
    fn background_palette(world: &World) -> [[f32; 3]; 8] {
        let light = Vector3::from(world.light_direction)
            .cast::<f32>()
            .try_normalize(1e-9)
            .unwrap_or(V3::z());
        let i = world.light_intensity;
        let lambert = |n: V3| (0.35 + 0.65 * n.dot(&light).max(0.0)) * i;
        let scale = |c: [f32; 3], f: f32| [c[0] * f, c[1] * f, c[2] * f];
        let up = lambert(V3::z());
        let (sin, cos) = world
            .belt
            .as_ref()
            .map_or((0.0, 1.0), |b| (b.yaw as f32).sin_cos());
        let side =
            |nu: f32, nv: f32| lambert(V3::new(nu * cos - nv * sin, nu * sin + nv * cos, 0.0));
        let belt = world.belt.as_ref().map_or([0.1; 3], |b| b.colour);
        let grey = [0.25, 0.25, 0.27];
        [
            scale([0.55, 0.58, 0.62], i),
            scale([0.30, 0.30, 0.33], up),
            scale(world.table.colour, up),
            scale(belt, up),
            scale(grey, side(-1.0, 0.0)),
            scale(grey, side(1.0, 0.0)),
            scale(grey, side(0.0, -1.0)),
            scale(grey, side(0.0, 1.0)),
        ]
    }

    /// Screen rectangle `[x0, x1) × [y0, y1)` that contains the object and its shadow.
    fn screen_rect(
        &self,
        obj: &SimObject,
        rot: &UnitQuaternion<f64>,
        surface_z: f64,
    ) -> (usize, usize, usize, usize) {
        let full = (0, self.width, 0, self.height);
        let c = Vector3::from(obj.position);
        let half = Vector3::from(obj.size) / 2.0;
        let shadow_r = obj.size[0].max(obj.size[1]) * 0.75;
        let mut pts = Vec::with_capacity(12);
        for k in 0..8 {
            let s = Vector3::new(
                if k & 1 == 0 { -1.0 } else { 1.0 },
                if k & 2 == 0 { -1.0 } else { 1.0 },
                if k & 4 == 0 { -1.0 } else { 1.0 },
            );
            pts.push(c + rot * half.component_mul(&s));
        }
        for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            pts.push(Vector3::new(
                c.x + dx * shadow_r,
                c.y + dy * shadow_r,
                surface_z,
            ));
        }
        let (mut x0, mut y0, mut x1, mut y1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in &pts {
            let q = self.model.to_camera(p);
            if q.z <= 1e-3 {
                return full;
            }
            // Beyond the image's own field the polynomial may fold: be conservative.
            if (q.x / q.z).hypot(q.y / q.z) > 1.5 * self.max_radius {
                return full;
            }
            let Some(uv) = self.model.project_camera(&q) else {
                return full;
            };
            x0 = x0.min(uv.x);
            y0 = y0.min(uv.y);
            x1 = x1.max(uv.x);
            y1 = y1.max(uv.y);
        }
        let clamp = |v: f64, hi: usize| v.clamp(0.0, hi as f64) as usize;
        let m = 3.0;
        (
            clamp(x0 - m, self.width),
            clamp(x1 + m + 1.0, self.width),
            clamp(y0 - m, self.height),
            clamp(y1 + m + 1.0, self.height),
        )
    }

    /// Renders `world` into `out` (resized to the camera's size); `frame` selects the
    /// noise. With `ids`, also writes the id image.
    pub fn render(
        &mut self,
        world: &World,
        frame: u64,
        options: &RenderOptions,
        out: &mut ImageFrame,
        mut ids: Option<&mut Vec<u8>>,
    ) {
        self.build_background(world);
        let (w, h) = (self.width, self.height);
        let n = w * h;
        out.width = w as u32;
        out.height = h as u32;
        out.format = crate::vision::frame::PixelFormat::Rgb8;
        out.data.resize(n * 3, 0);
        if out.camera != self.model.name {
            out.camera.clone_from(&self.model.name);
        }
        if let Some(ids) = ids.as_deref_mut() {
            ids.clear();
            ids.resize(n, 0);
        }

        // 1. Background.
        let belt = world.belt.as_ref();
        let travel = belt.map_or(0.0, |b| b.travel as f32);
        let palette = Self::background_palette(world);
        for (i, (px, dst)) in self.bg.iter().zip(out.data.chunks_exact_mut(3)).enumerate() {
            let k = match px.surface {
                Surface::Room => 0,
                Surface::Floor => 1,
                Surface::Table => 2,
                Surface::BeltTop => 3,
                Surface::BeltSide => 4 + usize::from(px.face & 3),
            };
            let mut f = px.tex;
            // Cleats every 10 cm, 1.5 cm wide, moving with the belt: lighter rubber.
            if px.surface == Surface::BeltTop && (px.hx - travel).rem_euclid(0.10) < 0.015 {
                f = 2.0 + 0.08 / palette[3][0].max(0.02);
            }
            let c = palette[k];
            dst.copy_from_slice(&[to_u8(c[0] * f), to_u8(c[1] * f), to_u8(c[2] * f)]);
            self.depth[i] = px.t;
        }

        let light = Vector3::from(world.light_direction)
            .cast::<f32>()
            .try_normalize(1e-9)
            .unwrap_or(V3::z());
        let intensity = world.light_intensity;
        let table_z = world.table.height;
        let belt_z = belt.map(|b| b.centre[2]);

        for (k, obj) in world.objects.iter().enumerate() {
            if obj
                .position
                .iter()
                .chain(obj.size.iter())
                .any(|v| !v.is_finite())
                || obj.size.iter().any(|&s| s <= 0.0)
            {
                continue;
            }
            let [qx, qy, qz, qw] = obj.orientation;
            let q = nalgebra::Quaternion::new(qw, qx, qy, qz);
            if q.norm().is_nan() || q.norm() <= 1e-9 {
                continue;
            }
            let rot = UnitQuaternion::from_quaternion(q);
            let bottom = obj.position[2] - obj.size[2] / 2.0;
            let surface_z = match belt_z {
                Some(bz) if (bottom - bz).abs() < (bottom - table_z).abs() => bz,
                _ => table_z,
            };
            let (x0, x1, y0, y1) = self.screen_rect(obj, &rot, surface_z);
            let rinv = rot
                .inverse()
                .to_rotation_matrix()
                .into_inner()
                .cast::<f32>();
            let centre = Vector3::from(obj.position).cast::<f32>();
            let o_local = rinv * (self.origin - centre);

            // 2. Contact shadow: darkest under the object, fading over 0.75 diameter.
            let gap = (bottom - surface_z).max(0.0) as f32;
            let rs = (obj.size[0].max(obj.size[1]) * 0.5) as f32;
            let strength = 0.55 * (1.0 - gap / 0.1).max(0.0);
            if strength > 0.0 {
                for y in y0..y1 {
                    for x in x0..x1 {
                        let i = y * w + x;
                        let px = &self.bg[i];
                        if !matches!(px.surface, Surface::Table | Surface::BeltTop)
                            || self.depth[i] < px.t
                        {
                            continue;
                        }
                        let (hx, hy) = if px.surface == Surface::BeltTop {
                            // Recover base-frame x, y from the ray for the belt.
                            let d = self.rays[i];
                            (self.origin.x + d[0] * px.t, self.origin.y + d[1] * px.t)
                        } else {
                            (px.hx, px.hy)
                        };
                        let dist = (hx - centre.x).hypot(hy - centre.y) / rs;
                        if dist < 1.5 {
                            let s = ((1.5 - dist) / 0.9).clamp(0.0, 1.0);
                            let f = 1.0 - strength * s * s * (3.0 - 2.0 * s);
                            for ch in &mut out.data[i * 3..i * 3 + 3] {
                                *ch = (f32::from(*ch) * f) as u8;
                            }
                        }
                    }
                }
            }

            // 3. The object.
            let base = obj.colour;
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * w + x;
                    let r = self.rays[i];
                    if r[0].is_nan() {
                        continue;
                    }
                    let d_local = rinv * V3::new(r[0], r[1], r[2]);
                    let Some(hit) = intersect(obj.class, &o_local, &d_local, &obj.size) else {
                        continue;
                    };
                    if hit.t >= self.depth[i] {
                        continue;
                    }
                    self.depth[i] = hit.t;
                    let n = rot
                        .transform_vector(&hit.normal.cast::<f64>())
                        .cast::<f32>();
                    let diffuse = n.dot(&light).max(0.0);
                    let mut shade = (0.35 + 0.65 * diffuse) * intensity;
                    let mut albedo = base;
                    let p = hit.local;
                    let mut spec = 0.0;
                    match (obj.class, hit.part) {
                        (ObjectClass::Orange, _) => {
                            shade *= 0.93 + 0.07 * cell_noise(p.x, p.y, p.z, 250.0);
                        }
                        (ObjectClass::Bottle, part) => {
                            if part == Part::Label {
                                albedo = [base[0] * 0.7, base[1] * 0.7, base[2] * 0.7];
                            } else if part == Part::Cap {
                                albedo = [0.85, 0.85, 0.85];
                            }
                            let v = -V3::new(r[0], r[1], r[2]);
                            let hv = (light + v).try_normalize(1e-9).unwrap_or(V3::z());
                            spec = 0.5 * n.dot(&hv).max(0.0).powi(40) * intensity;
                        }
                        (ObjectClass::Bowl, Part::Inside) => shade *= 0.85,
                        (ObjectClass::Bowl, Part::Rim) => shade *= 1.1,
                        (ObjectClass::Bowl, _) => {}
                    }
                    let c = [
                        albedo[0] * shade + spec,
                        albedo[1] * shade + spec,
                        albedo[2] * shade + spec,
                    ];
                    out.data[i * 3..i * 3 + 3].copy_from_slice(&rgb_u8(c, 1.0));
                    if let Some(ids) = ids.as_deref_mut() {
                        ids[i] = u8::try_from(k + 1).unwrap_or(u8::MAX);
                    }
                }
            }
        }

        // 4. The arm and the hand, over the objects where they are nearer.
        for part in &world.robot {
            self.draw_part(part, &light, intensity, out, ids.as_deref_mut());
        }

        // 5. Noise: triangular approximation of N(0, σ²) from 2 × 10 bits per channel.
        if options.noise_std > 0.0 {
            let scale = options.noise_std / 417.6;
            let key = mix(options.seed ^ mix(frame.wrapping_add(0x5851_f42d_4c95_7f2d)));
            for (i, px) in out.data.chunks_exact_mut(3).enumerate() {
                let mut bits = mix(key ^ i as u64);
                for ch in px.iter_mut() {
                    let a = (bits & 1023) as f32;
                    let b = ((bits >> 10) & 1023) as f32;
                    bits >>= 20;
                    let v = f32::from(*ch) + (a + b - 1023.0) * scale;
                    *ch = v.clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
}

/// Entry distance of the unit ray `o + t d` into the capsule `a`–`b` of radius `r`, and
/// the outward normal there (Quílez's ray–capsule intersection: the cylinder, then the
/// nearer end cap's sphere).
fn intersect_capsule(o: &V3, d: &V3, a: &V3, b: &V3, r: f32) -> Option<(f32, V3)> {
    let ba = b - a;
    let oa = o - a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let k2 = baba - bard * bard;
    if k2 > 1e-12 && baba > 1e-12 {
        let k1 = baba * rdoa - baoa * bard;
        let k0 = baba * oaoa - baoa * baoa - r * r * baba;
        let h = k1 * k1 - k2 * k0;
        if h < 0.0 {
            return None;
        }
        let t = (-k1 - h.sqrt()) / k2;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t > 1e-6 {
            let p = o + d * t;
            let n = (p - a - ba * (y / baba)) / r;
            return Some((t, n));
        }
    }
    // The end caps: the sphere at the end on the ray's side of the cylinder.
    let mut best: Option<(f32, V3)> = None;
    for c in [a, b] {
        let oc = o - c;
        let hb = d.dot(&oc);
        let h = hb * hb - (oc.dot(&oc) - r * r);
        if h < 0.0 {
            continue;
        }
        let t = -hb - h.sqrt();
        if t > 1e-6 && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, (o + d * t - c) / r));
        }
    }
    best
}

/// Entry distance of the ray `o + t d` (box frame) into the box `|x| ≤ half`, and the
/// outward normal of the face it enters (box frame).
fn intersect_cuboid(o: &V3, d: &V3, half: &V3) -> Option<(f32, V3)> {
    let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
    let mut axis = 0;
    for k in 0..3 {
        let (a, b) = slab(o[k], d[k], -half[k], half[k])?;
        if a > t0 {
            t0 = a;
            axis = k;
        }
        t1 = t1.min(b);
    }
    if t0 > t1 || t0 <= 1e-6 {
        return None;
    }
    let mut n = V3::zeros();
    n[axis] = if d[axis] > 0.0 { -1.0 } else { 1.0 };
    Some((t0, n))
}

impl SimRenderer {
    /// Screen rectangle `[x0, x1) × [y0, y1)` of the pixels whose rays pass through the
    /// sphere `centre`, `radius` (base frame); `None` when none does. Rays are tested on
    /// a grid of every [`GRID`]th pixel against the sphere grown by twice the distance
    /// between grid rays at its range, and the rectangle of the hits is grown by a grid
    /// step, so no pixel of the sphere is left out (the whole image when the camera is
    /// inside the sphere).
    fn sphere_rect(&self, centre: &V3, radius: f32) -> Option<(usize, usize, usize, usize)> {
        const GRID: usize = 8;
        if self.width == 0 || self.height == 0 {
            return None;
        }
        let rel = centre - self.origin;
        let dist = rel.norm();
        if dist <= radius {
            return Some((0, self.width, 0, self.height));
        }
        let step = GRID as f32
            / self
                .model
                .intrinsics
                .fx
                .min(self.model.intrinsics.fy)
                .max(1.0) as f32;
        let grown = radius + 2.0 * step * dist;
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        let sample = |x: usize, y: usize| -> bool {
            let r = self.rays[y * self.width + x];
            if r[0].is_nan() {
                return false;
            }
            let d = V3::new(r[0], r[1], r[2]);
            let along = rel.dot(&d);
            along > -grown && (rel - d * along.max(0.0)).norm_squared() < grown * grown
        };
        let xs = (0..self.width).step_by(GRID).chain([self.width - 1]);
        for x in xs {
            for y in (0..self.height).step_by(GRID).chain([self.height - 1]) {
                if sample(x, y) {
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x);
                    y1 = y1.max(y);
                }
            }
        }
        (x0 <= x1).then(|| {
            (
                x0.saturating_sub(GRID),
                (x1 + GRID + 1).min(self.width),
                y0.saturating_sub(GRID),
                (y1 + GRID + 1).min(self.height),
            )
        })
    }

    /// Draws one part of the robot with the depth test (its pixels are background in the
    /// id image: the objects' boxes are what the arm leaves visible).
    fn draw_part(
        &mut self,
        part: &RobotPart,
        light: &V3,
        intensity: f32,
        out: &mut ImageFrame,
        mut ids: Option<&mut Vec<u8>>,
    ) {
        let f = |v: [f64; 3]| V3::new(v[0] as f32, v[1] as f32, v[2] as f32);
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        // The shape as a function of the pixel's ray, and its bounding sphere (base frame)
        // for the screen rectangle.
        let (bound, shape): ((V3, f32), Box<RayHit>) = match part.shape {
            PartShape::Capsule { a, b, radius } => {
                if !(finite(&a) && finite(&b) && radius.is_finite() && radius > 0.0) {
                    return;
                }
                let (o, pa, pb, r) = (self.origin, f(a), f(b), radius as f32);
                (
                    ((pa + pb) / 2.0, (pb - pa).norm() / 2.0 + r),
                    Box::new(move |d: &V3| intersect_capsule(&o, d, &pa, &pb, r)),
                )
            }
            PartShape::Cuboid {
                centre,
                orientation,
                half,
            } => {
                let [qx, qy, qz, qw] = orientation;
                let q = nalgebra::Quaternion::new(qw, qx, qy, qz);
                if !(finite(&centre) && finite(&half) && q.norm() > 1e-9) {
                    return;
                }
                let rot = UnitQuaternion::from_quaternion(q);
                let rinv = rot
                    .inverse()
                    .to_rotation_matrix()
                    .into_inner()
                    .cast::<f32>();
                let r = rot.to_rotation_matrix().into_inner().cast::<f32>();
                let o_local = rinv * (self.origin - f(centre));
                let h = f(half);
                (
                    (f(centre), h.norm()),
                    Box::new(move |d: &V3| {
                        intersect_cuboid(&o_local, &(rinv * d), &h).map(|(t, n)| (t, r * n))
                    }),
                )
            }
        };
        let Some((x0, x1, y0, y1)) = self.sphere_rect(&bound.0, bound.1) else {
            return;
        };
        let w = self.width;
        for y in y0..y1 {
            for x in x0..x1 {
                let i = y * w + x;
                let r = self.rays[i];
                if r[0].is_nan() {
                    continue;
                }
                let Some((t, n)) = shape(&V3::new(r[0], r[1], r[2])) else {
                    continue;
                };
                if t >= self.depth[i] {
                    continue;
                }
                self.depth[i] = t;
                let shade = (0.35 + 0.65 * n.dot(light).max(0.0)) * intensity;
                out.data[i * 3..i * 3 + 3].copy_from_slice(&rgb_u8(part.colour, shade));
                if let Some(ids) = ids.as_deref_mut() {
                    ids[i] = 0;
                }
            }
        }
    }
}

/// A shape's entry distance and outward normal along a pixel's unit ray (base frame).
type RayHit = dyn Fn(&V3) -> Option<(f32, V3)>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::vision::camera::CameraModel;

    fn sim_cameras() -> Vec<CameraModel> {
        let c = Config::embedded_sim().expect("sim config");
        c.cameras
            .iter()
            .map(|c| CameraModel::from_config(c).expect("camera"))
            .collect()
    }

    fn render(cam: &CameraModel, world: &World, seed: u64) -> (ImageFrame, Vec<u8>) {
        let mut r = SimRenderer::new(cam);
        let mut f = ImageFrame::new_rgb8(&cam.name, 1, 1);
        let mut ids = Vec::new();
        r.render(
            world,
            0,
            &RenderOptions {
                noise_std: 2.0,
                seed,
            },
            &mut f,
            Some(&mut ids),
        );
        (f, ids)
    }

    #[test]
    fn same_seed_same_bits_other_seed_other_noise() {
        let cams = sim_cameras();
        let w = World::demo();
        let (a, _) = render(&cams[0], &w, 7);
        let (b, _) = render(&cams[0], &w, 7);
        let (c, _) = render(&cams[0], &w, 8);
        assert!(a.is_consistent());
        assert_eq!(a.data, b.data);
        assert_ne!(a.data, c.data);
    }

    #[test]
    fn objects_appear_where_the_camera_model_projects_them() {
        let cams = sim_cameras();
        let w = World::demo();
        for cam in &cams {
            let (_, ids) = render(cam, &w, 1);
            let boxes = boxes_from_ids(&ids, cam.intrinsics.width as usize, w.objects.len());
            for (obj, b) in w.objects.iter().zip(&boxes) {
                let Some((b, _)) = b else {
                    // The side camera may not see everything; the top camera must.
                    assert_ne!(cam.name, "top", "{:?} not seen from the top", obj.class);
                    continue;
                };
                let uv = cam.project(&Vector3::from(obj.position)).expect("in front");
                assert!(
                    uv.x >= b.xmin - 1.0
                        && uv.x <= b.xmax + 1.0
                        && uv.y >= b.ymin - 1.0
                        && uv.y <= b.ymax + 1.0,
                    "{}: {:?} centre {uv} outside {b}",
                    cam.name,
                    obj.class
                );
            }
        }
    }

    #[test]
    fn an_orange_from_the_top_is_round_and_orange() {
        let cams = sim_cameras();
        let mut w = World::default();
        w.objects
            .push(SimObject::standing(ObjectClass::Orange, 0.64, 0.375, 0.0));
        let (f, ids) = render(&cams[0], &w, 1);
        let boxes = boxes_from_ids(&ids, 640, 1);
        let (b, n) = boxes[0].expect("seen");
        // 8 cm at ~1.025 m with f = 494 px: ~38.5 px across, nearly square.
        assert!(
            (b.width() - 38.5).abs() < 3.0 && (b.height() - 38.5).abs() < 3.0,
            "{b}"
        );
        let disc = std::f64::consts::PI / 4.0 * b.width() * b.height();
        assert!((n as f64 / disc - 1.0).abs() < 0.1, "area {n} vs {disc}");
        let (cx, cy) = b.centre();
        let [r, g, bl] = f.rgb(cx as u32, cy as u32).expect("inside");
        assert!(r > g && g > bl && r > 150, "{r} {g} {bl}");
    }

    #[test]
    fn the_bowl_is_hollow_from_above() {
        let cams = sim_cameras();
        let mut w = World {
            belt: None,
            ..World::default()
        };
        w.objects
            .push(SimObject::standing(ObjectClass::Bowl, 0.64, 0.375, 0.0));
        let mut r = SimRenderer::new(&cams[0]);
        let mut f = ImageFrame::new_rgb8("top", 1, 1);
        let mut ids = Vec::new();
        r.render(
            &w,
            0,
            &RenderOptions {
                noise_std: 0.0,
                seed: 1,
            },
            &mut f,
            Some(&mut ids),
        );
        // Straight down the axis: the ray hits the inside bottom of the bowl, deeper than
        // the rim: its depth is larger than the distance to the rim plane.
        let i = 240 * 640 + 320;
        assert_eq!(ids[i], 1);
        let rim_distance = 1.065 - 0.065;
        assert!(r.depth[i] > rim_distance as f32 + 0.03, "{}", r.depth[i]);
    }

    #[test]
    fn belt_travel_moves_the_cleats() {
        let cams = sim_cameras();
        let mut w = World::default();
        let (a, _) = render(&cams[0], &w, 1);
        if let Some(b) = w.belt.as_mut() {
            b.travel = 0.05;
        }
        let (b, _) = render(&cams[0], &w, 1);
        assert_ne!(a.data, b.data);
    }

    #[test]
    fn degenerate_objects_are_skipped_not_panicking() {
        let cams = sim_cameras();
        let mut w = World::demo();
        w.objects[0].size = [f64::NAN, 0.1, 0.1];
        w.objects[1].orientation = [0.0; 4];
        w.objects[2].size = [0.0, 0.0, 0.0];
        let (f, ids) = render(&cams[0], &w, 1);
        assert!(f.is_consistent());
        assert!(ids.iter().all(|&i| i == 0));
    }
}
