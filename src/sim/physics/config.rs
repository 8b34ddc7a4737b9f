//! `[world.objects.<class>]`: the simulated objects' real sizes, masses and friction, and
//! how much each trial varies them (uniform in ± the stated range).
//!
//! Sources of the defaults (each value is from the source named beside it, or marked an
//! estimate where no measurement was at hand):
//! - orange: USDA FoodData Central, "Oranges, raw, all commercial varieties" (09200):
//!   medium, 2⅝″ (67 mm) = 131 g; large, 3 1/16″ (78 mm) = 184 g. Scaled by volume to
//!   75 mm the two give 164–184 g: 175 ± 25 g.
//! - bottle: a 0.5 l PET water bottle, 65 × 200 mm (issue 12's size), full: 500 g water
//!   plus ≈ 20 g of PET (estimate for a standard 0.5 l bottle).
//! - bowl: the render's 150 × 65 mm soup bowl with a 4 mm wall (estimate of a plastic
//!   bowl; the Franka Hand grasps it by that wall), mass 150 g (estimate, plastic).
//! - friction: sliding coefficient against the finger pads and the table. No measured
//!   values for these pairs were at hand: 0.8 (orange peel, soft), 0.5 (PET), 0.6 (plastic
//!   bowl) are estimates within the 0.3–1.0 range of rubber/polymer on fruit skin or
//!   plastic, with ± 0.1–0.2 per trial; the README reports them as estimates.
//! - rolling friction (the orange): 1 mm, an estimate of the lever arm of a soft fruit's
//!   rolling resistance (without it a rigid sphere never stops rolling: MuJoCo's rigid
//!   ball rolls at 2/7 of belt speed forever, ../shared/DEPENDENCIES.md).

use serde::{Deserialize, Serialize};

use crate::object::ObjectClass;

/// `[world.objects.<class>]`: one class's physical properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectPhysics {
    /// Nominal bounding box `[x, y, z]` (m): sphere diameter; cylinder or bowl diameter,
    /// diameter, height.
    pub size_m: [f64; 3],
    /// Each trial scales the size by a factor so that the diameter varies by ± this (m).
    pub size_variation_m: f64,
    /// Nominal mass (kg).
    pub mass_kg: f64,
    /// ± variation of the mass per trial (kg).
    pub mass_variation_kg: f64,
    /// Sliding friction coefficient against finger pads, table and belt.
    pub friction: f64,
    /// ± variation of the friction coefficient per trial.
    pub friction_variation: f64,
    /// Rolling friction (m): resistance of a rolling contact (0 = none).
    pub rolling_friction_m: f64,
    /// Wall thickness of a hollow object (m; the bowl's; ignored otherwise).
    pub wall_m: f64,
    /// Largest tilt of the object's up axis at spawn (deg).
    pub tilt_deg: f64,
}

/// `[world.objects]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectsConfig {
    /// The orange.
    pub orange: ObjectPhysics,
    /// The bottle.
    pub bottle: ObjectPhysics,
    /// The bowl.
    pub bowl: ObjectPhysics,
}

impl Default for ObjectsConfig {
    fn default() -> Self {
        ObjectsConfig {
            orange: ObjectPhysics {
                size_m: [0.075, 0.075, 0.075],
                size_variation_m: 0.003,
                mass_kg: 0.175,
                mass_variation_kg: 0.025,
                friction: 0.8,
                friction_variation: 0.2,
                rolling_friction_m: 0.001,
                wall_m: 0.0,
                tilt_deg: 0.0,
            },
            bottle: ObjectPhysics {
                size_m: [0.065, 0.065, 0.20],
                size_variation_m: 0.002,
                mass_kg: 0.52,
                mass_variation_kg: 0.02,
                friction: 0.5,
                friction_variation: 0.1,
                rolling_friction_m: 0.0,
                wall_m: 0.0,
                tilt_deg: 2.0,
            },
            bowl: ObjectPhysics {
                size_m: [0.15, 0.15, 0.065],
                size_variation_m: 0.004,
                mass_kg: 0.15,
                mass_variation_kg: 0.03,
                friction: 0.6,
                friction_variation: 0.15,
                rolling_friction_m: 0.0,
                wall_m: 0.004,
                tilt_deg: 2.0,
            },
        }
    }
}

impl ObjectsConfig {
    /// The properties of `class`.
    pub fn of(&self, class: ObjectClass) -> &ObjectPhysics {
        match class {
            ObjectClass::Orange => &self.orange,
            ObjectClass::Bottle => &self.bottle,
            ObjectClass::Bowl => &self.bowl,
        }
    }

    /// Checks the values: `(key, message)` of the first bad one.
    pub fn check(&self) -> Result<(), (String, String)> {
        for class in ObjectClass::ALL {
            let o = self.of(class);
            let key = |k: &str| format!("world.objects.{}.{k}", class.name());
            for (i, s) in o.size_m.iter().enumerate() {
                if !(s.is_finite() && (0.01..=0.5).contains(s)) {
                    return Err((
                        key(&format!("size_m[{i}]")),
                        format!("is {s}; allowed 0.01 to 0.5 m"),
                    ));
                }
            }
            for (k, v, lo, hi) in [
                (
                    "size_variation_m",
                    o.size_variation_m,
                    0.0,
                    o.size_m[0] / 4.0,
                ),
                ("mass_kg", o.mass_kg, 0.005, 5.0),
                (
                    "mass_variation_kg",
                    o.mass_variation_kg,
                    0.0,
                    o.mass_kg / 2.0,
                ),
                ("friction", o.friction, 0.05, 3.0),
                (
                    "friction_variation",
                    o.friction_variation,
                    0.0,
                    o.friction - 0.05,
                ),
                ("rolling_friction_m", o.rolling_friction_m, 0.0, 0.05),
                ("tilt_deg", o.tilt_deg, 0.0, 30.0),
            ] {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return Err((key(k), format!("is {v}; allowed {lo} to {hi}")));
                }
            }
            if class == ObjectClass::Bowl
                && !(o.wall_m.is_finite() && o.wall_m >= 0.001 && o.wall_m <= o.size_m[0] / 4.0)
            {
                return Err((
                    key("wall_m"),
                    format!(
                        "is {}; allowed 0.001 to a quarter of the diameter",
                        o.wall_m
                    ),
                ));
            }
        }
        Ok(())
    }
}
