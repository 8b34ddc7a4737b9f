//! The shape correction of a two-camera localization: a box's centre is not the
//! projection of the object's centre, so the bias of the class's nominal shape is removed
//! (see [`localize_shape_corrected`]). Used by the daemon's inference stage and the
//! batch trials' camera model alike.

use nalgebra::{UnitQuaternion, Vector2, Vector3};

use super::Localizer;
use crate::object::{ObjectClass, surface_points};
use crate::vision::{BoundingBox, CameraModel};

/// Localizes from a top and a side box, removing the box-centre bias of the class's
/// shape ([`localize_shape_corrected_views`] with the first two cameras).
///
/// A box's centre is not the projection of the object's centre: the near parts of a
/// round object look bigger (a bowl's rim, seen obliquely from above, shifts its box
/// by about a centimetre). With the class's nominal shape (upright, typical size) the
/// bias at a position `p` is `b(p) = centre(box of the shape at p) − π(p)`; the
/// measured centres are corrected by `b(p)` and `p` re-triangulated, twice (the bias
/// changes slowly with `p`, so this fixed point converges at once). Returns `None` when
/// the localizer refuses the boxes.
pub fn localize_shape_corrected(
    localizer: &Localizer,
    class: ObjectClass,
    top: &BoundingBox,
    side: &BoundingBox,
    points: &mut Vec<Vector3<f64>>,
) -> Option<Vector3<f64>> {
    localize_shape_corrected_views(localizer, class, &[(0, *top), (1, *side)], points)
}

/// Localizes from `(camera index, box)` views ([`Localizer::localize_views`]), removing
/// the box-centre bias of the class's shape.
///
/// A box's centre is not the projection of the object's centre: the near parts of a
/// round object look bigger (a bowl's rim, seen obliquely from above, shifts its box
/// by about a centimetre). With the class's nominal shape (upright, typical size) the
/// bias at a position `p` is `b(p) = centre(box of the shape at p) − π(p)` per camera;
/// the measured centres are corrected by `b(p)` and `p` re-triangulated, twice (the bias
/// changes slowly with `p`, so this fixed point converges at once). Returns `None` when
/// the localizer refuses the boxes.
pub fn localize_shape_corrected_views(
    localizer: &Localizer,
    class: ObjectClass,
    views: &[(usize, BoundingBox)],
    points: &mut Vec<Vector3<f64>>,
) -> Option<Vector3<f64>> {
    // Boxes cut by the image border are left out once; the shifted copies below are not
    // checked again (a shift towards the border does not make the object cut).
    let method = localizer.method();
    let views = localizer.whole_views(method, views).ok()?;
    let mut p = localizer
        .localize_whole_views(method, &views)
        .ok()?
        .position;
    let shift = |b: &BoundingBox, d: Vector2<f64>| {
        BoundingBox::new(b.xmin - d.x, b.ymin - d.y, b.xmax - d.x, b.ymax - d.y)
    };
    let mut shifted = views.clone();
    for _ in 0..2 {
        surface_points(
            class,
            &p,
            &UnitQuaternion::identity(),
            class.typical_size(),
            points,
        );
        let bias = |camera: &CameraModel| -> Option<Vector2<f64>> {
            let b = projected_box(camera, points)?;
            let (cx, cy) = b.centre();
            Some(Vector2::new(cx, cy) - camera.project(&p)?)
        };
        for (s, (index, b)) in shifted.iter_mut().zip(&views) {
            s.1 = shift(b, bias(localizer.camera(*index)?)?);
        }
        p = localizer
            .localize_whole_views(method, &shifted)
            .ok()?
            .position;
    }
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// The bounding box of the projections of `points` into `camera` (not clipped to the
/// image); `None` when a point does not project (behind the camera).
pub fn projected_box(camera: &CameraModel, points: &[Vector3<f64>]) -> Option<BoundingBox> {
    let (mut xmin, mut ymin, mut xmax, mut ymax) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in points {
        let px: Vector2<f64> = camera.project(p)?;
        xmin = xmin.min(px.x);
        xmax = xmax.max(px.x);
        ymin = ymin.min(px.y);
        ymax = ymax.max(px.y);
    }
    Some(BoundingBox::new(xmin, ymin, xmax, ymax))
}
