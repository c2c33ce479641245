//! One bench per stage of the frame pipeline, plus the whole frame, on shared
//! generated data: 20,000 strands of the `default` hairgen preset on the default
//! scene's head, rendered at 512×512 with the default scene's three lights.
//!
//! `cargo bench --bench stages` — criterion reports each stage's time per frame;
//! throughput is in the stage's own items (segments, records, fragments).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hairblend::render::blend::{BlendMode, TileBlender};
use hairblend::render::cull::{TileDepths, classify, visible_bounds, visible_objects};
use hairblend::render::project::{ProjectInput, project};
use hairblend::render::record::{Record, key_tile};
use hairblend::render::setup::FrameSetup;
use hairblend::render::shadow::Receivers;
use hairblend::render::tiles::Tiles;
use hairblend::render::{Compositing, Skips};
use hairblend::render::{RenderSettings, render_frame};
use hairblend::scene::Scene;
use std::hint::black_box;
use std::sync::Mutex;

fn scene() -> Scene {
    let mut scene = hairblend::scene::file::default_scene().expect("the default scene loads");
    let text = hairblend::scene::file::DEFAULT_SCENE
        .replace("{ preset = \"default\" }", "{ preset = \"default\", strands = 20000 }");
    scene.hair = hairblend::scene::parse(&text, "bench.toml".as_ref()).expect("scene parses").hair;
    scene.camera.width = 512;
    scene.camera.height = 512;
    scene
}

fn bench(c: &mut Criterion) {
    let scene = scene();
    let setup = FrameSetup::new(&scene);
    let tiles = Tiles::new(512, 512, 32).expect("a small grid");
    let cancel = hairblend::cancel::CancelToken::new();
    let bins = hairblend::render::plate::bins(&setup);
    let depth = hairblend::render::plate::depth(&setup, &bins);
    let depths = TileDepths::new(&depth, tiles);
    let mut cull_stats = Default::default();
    let states = classify(&setup, Some(&depths), &mut cull_stats);
    let visible = visible_bounds(&setup, &states);
    let objects = visible_objects(&setup, Some(&depths));
    let settings: Vec<_> = scene.lights.iter().map(|l| l.shadow.clone()).collect();
    let shadows = hairblend::render::shadow::build(
        &setup,
        &settings,
        Receivers::Visible { hair: &visible, objects: &objects },
        true,
        &mut Default::default(),
    )
    .unwrap();
    let plate = hairblend::render::plate::render(&setup, &bins, &shadows);
    let input = ProjectInput {
        setup: &setup,
        shadows: &shadows,
        tiles,
        span: tiles.span(hairblend::image::region::Region::whole(tiles.width, tiles.height)),
        back_to_front: true,
        chunks: &states,
        tile_depths: Some(&depths),
        skips: Skips::ALL,
        lod: None,
        cancel: &cancel,
    };
    let collect = || {
        let out = Mutex::new(Vec::new());
        let stats = project(&input, &|mut batch: Vec<Record>| {
            out.lock().expect("not poisoned").append(&mut batch);
            Ok(batch)
        })
        .unwrap();
        (out.into_inner().expect("not poisoned"), stats)
    };
    let (mut records, pstats) = collect();
    let segments = pstats.segments_read;

    let mut g = c.benchmark_group("stage");
    g.sample_size(10);
    g.throughput(Throughput::Elements(setup.hair[0].chunk_bounds.len() as u64));
    g.bench_function("cull", |b| {
        b.iter(|| {
            let d = hairblend::render::plate::depth(&setup, &bins);
            let t = TileDepths::new(&d, tiles);
            black_box(classify(&setup, Some(&t), &mut Default::default()))
        });
    });
    g.throughput(Throughput::Elements(segments * scene.lights.len() as u64));
    g.bench_function("shadow pass", |b| {
        b.iter(|| {
            hairblend::render::shadow::build(
                &setup,
                &settings,
                Receivers::Visible { hair: &visible, objects: &objects },
                true,
                &mut Default::default(),
            )
            .unwrap()
        });
    });
    g.throughput(Throughput::Elements(512 * 512));
    g.bench_function("scene pass", |b| b.iter(|| black_box(hairblend::render::plate::render(&setup, &bins, &shadows))));
    g.throughput(Throughput::Elements(segments));
    g.bench_function("project and shade", |b| b.iter(|| black_box(collect())));
    g.throughput(Throughput::Elements(records.len() as u64));
    g.bench_function("bin and sort", |b| {
        b.iter_batched(
            || records.clone(),
            |mut r| hairblend::render::sort::sort_in_place(&mut r, tiles.count()),
            criterion::BatchSize::LargeInput,
        );
    });
    let starts = hairblend::render::sort::sort_in_place(&mut records, tiles.count());
    let mode = BlendMode { compositing: Compositing::Over, skip_opaque_tiles: true };
    g.bench_function("rasterize and blend", |b| {
        b.iter(|| {
            let mut fragments = 0;
            for t in 0..tiles.count() {
                let mut blender = TileBlender::new(tiles.rect(t), &plate, mode);
                for r in &records[starts[t as usize] as usize..starts[t as usize + 1] as usize] {
                    debug_assert_eq!(key_tile(r.key), t);
                    blender.push(r);
                }
                fragments += blender.finish().fragments;
            }
            black_box(fragments)
        });
    });
    g.throughput(Throughput::Elements(segments));
    g.bench_function("end to end", |b| b.iter(|| black_box(render_frame(&scene, &RenderSettings::default()).unwrap())));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
