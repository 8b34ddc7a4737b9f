//! Criterion benchmarks of the vision stage on one core:
//! - `render/top`, `render/side`: one 640×480 frame of the demo scene through each sim
//!   camera (two cameras at 30 FPS need ≤ 16.7 ms per frame on one core).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd::config::Config;
use graspd::vision::sim::{RenderOptions, SimRenderer, World};
use graspd::vision::{CameraModel, ImageFrame};

fn benches(c: &mut Criterion) {
    let config = Config::embedded_sim().expect("config");
    let world = World::demo();
    let options = RenderOptions::default();
    for cam in &config.cameras {
        let model = CameraModel::from_config(cam).expect("camera");
        let mut r = SimRenderer::new(&model);
        let mut frame = ImageFrame::new_rgb8(&model.name, 1, 1);
        let mut k = 0u64;
        c.bench_function(&format!("render/{}", model.name), |b| {
            b.iter(|| {
                k += 1;
                r.render(black_box(&world), k, &options, &mut frame, None);
                black_box(&frame.data);
            })
        });
    }
}

criterion_group!(vision, benches);
criterion_main!(vision);
