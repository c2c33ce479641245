//! What a scene's own settings allocate: every shadowed light's buffers, the shadow
//! pass's scratch, and hair generated into memory — the part of a frame's memory plan
//! ([`crate::memory::plan`]) that the scene file alone decides.
//!
//! Input: the lights, and the parameters of each `generate` table. Output: plan
//! [`Item`]s naming the light or layer, its setting and its line; the loader checks
//! them against the budget before it generates any hair ([`check_before_generating`]),
//! and the renderer adds the frame's own items (`render/footprint.rs`).
//!
//! Invariants: upper bounds, exact where the view count is known — a point light
//! counts a cube of six views (it takes one only when it sits among what it lights,
//! known once the hair is placed), and a light counts even if no caster or receiver
//! ends up in its view. Generated hair counts the segment file the raw codec writes
//! ([`HairParams::file_bytes`]).
//!
//! Cost: O(lights + layers).

use super::{Light, LightKind, ShadowTechnique};
use crate::ingest::format::WriterOptions;
use crate::ingest::hairgen::HairParams;
use crate::memory::plan::{self, Footprint, Item, Kind, Stage, Stages};
use std::path::Path;

/// The views a light's shadow may take: none without shadows, six for a point
/// light (a cube), else one.
pub fn shadow_views(light: &Light) -> u64 {
    match light.kind {
        _ if !light.shadow.enabled => 0,
        LightKind::Point { .. } => 6,
        _ => 1,
    }
}

/// The lights' shadow items: per shadowed light its buffers, alive in `kept`; and
/// the shadow pass's scratch — the largest view's drawing scratch and, with hair, a
/// batch of projected hair and each of `threads` workers' crossings of a band —
/// alive in [`Stage::Shadows`].
pub fn shadow_items(lights: &[Light], kept: Stages, has_hair: bool, threads: u64) -> Vec<Item> {
    let mut items = Vec::new();
    let mut scratch: Option<(u64, &Light)> = None;
    for light in lights {
        let views = shadow_views(light);
        if views == 0 {
            continue;
        }
        let s = &light.shadow;
        let layers = (s.technique == ShadowTechnique::Opacity).then_some(s.layers);
        let (view, drawing) = plan::shadow_view_bytes(s.resolution, layers);
        if scratch.is_none_or(|(b, _)| drawing > b) {
            scratch = Some((drawing, light));
        }
        let how = match layers {
            Some(l) => format!("{l} opacity layer{}", if l == 1 { "" } else { "s" }),
            None => "binary buffer".into(),
        };
        let cube = if views > 1 { format!(", up to {views} views (a point light's cube)") } else { String::new() };
        let setting = format!("shadow.resolution = {}, {how}{cube}", s.resolution);
        items.push(Item::new(Kind::ShadowBuffers, kept, views * view, setting).owned_by(owner(light), light.line));
    }
    let batch = if has_hair { plan::SHADOW_BATCH_BYTES + threads * plan::SHADOW_CROSSING_BYTES } else { 0 };
    if let Some((drawing, light)) = scratch.filter(|(d, _)| d + batch > 0) {
        let setting = format!(
            "the largest view's layer sums while drawn, shadow.resolution = {}, a batch of projected hair, and each of {threads} workers' crossings of a band",
            light.shadow.resolution
        );
        let item = Item::new(Kind::ShadowScratch, Stages::of(&[Stage::Shadows]), drawing + batch, setting);
        items.push(item.owned_by(owner(light), light.line));
    }
    items
}

/// How a light is named in a plan: by name, and as the default rig's when it has no line.
fn owner(light: &Light) -> String {
    if light.line == 0 { format!("light `{}` (default rig)", light.name) } else { format!("light `{}`", light.name) }
}

/// The items of a hair layer generated into memory: its segment file, alive
/// throughout, and the generator's working memory while it is made.
pub fn generated_items(params: &HairParams, layer: &str, key: &str, line: usize) -> [Item; 2] {
    let options = WriterOptions::default();
    let (strands, points, _) = params.totals();
    let counts = match params.segments_total {
        Some(s) => format!("{key}.generate: strands = {strands}, segments_total = {s}"),
        None => format!("{key}.generate: strands = {strands} × points_per_strand = {}", params.points_per_strand),
    };
    let setting = format!("{counts}: {points} points");
    let owner = format!("hair layer `{layer}`");
    let all = Stages::from_to(Stage::Load, Stage::Write);
    let threads = rayon::current_num_threads();
    [
        Item::new(Kind::GeneratedHair, all, params.file_bytes(&options), setting.clone()).owned_by(&owner, line),
        Item::new(
            Kind::HairGeneration,
            Stages::of(&[Stage::Load]),
            params.generation_bytes(&options, threads),
            setting,
        )
        .owned_by(owner, line),
    ]
}

/// A layer to generate: its name, its key (`hair[0]`), its line and its parameters.
pub(super) struct ToGenerate<'a> {
    pub name: String,
    pub key: String,
    pub line: usize,
    pub params: &'a HairParams,
}

/// Refuses, before any hair is generated, a scene whose shadow buffers and
/// generated hair cannot fit `budget` plus [`plan::FIXED_ALLOWANCE`]: the part of
/// the frame's plan the scene file alone decides (the image size is left to the
/// render, since --width, --height and --plate may change it).
pub(super) fn check_before_generating(
    path: &Path,
    lights: &[Light],
    layers: &[ToGenerate<'_>],
    has_hair: bool,
    budget: u64,
) -> Result<(), Box<plan::OverBudget>> {
    let threads = rayon::current_num_threads() as u64;
    let mut items = shadow_items(lights, Stages::from_to(Stage::Shadows, Stage::Write), has_hair, threads);
    for l in layers {
        items.extend(generated_items(l.params, &l.name, &l.key, l.line));
    }
    Footprint::new(path, items).check(budget)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ShadowSettings;
    use glam::{DVec3, Vec3};

    fn light(name: &str, kind: LightKind, shadow: ShadowSettings, line: usize) -> Light {
        Light { name: name.into(), kind, intensity: Vec3::ONE, shadow, line }
    }

    #[test]
    fn a_point_light_counts_a_cube_and_a_light_without_shadows_nothing() {
        let s = ShadowSettings { resolution: 256, ..Default::default() };
        let lights = [
            light("p", LightKind::Point { position: DVec3::Y }, s.clone(), 3),
            light(
                "off",
                LightKind::Directional { direction: DVec3::NEG_Y },
                ShadowSettings { enabled: false, ..s.clone() },
                9,
            ),
        ];
        let items = shadow_items(&lights, Stages::of(&[Stage::Shadows]), false, 1);
        assert_eq!(items.len(), 2, "the point light's buffers and the pass's scratch");
        let (view, drawing) = plan::shadow_view_bytes(256, Some(s.layers));
        assert_eq!(items[0].bytes, 6 * view);
        assert!(items[0].setting.contains("up to 6 views"), "{}", items[0].setting);
        assert_eq!((items[1].kind, items[1].bytes), (Kind::ShadowScratch, drawing));
    }

    #[test]
    fn generated_hair_counts_the_file_it_will_write() {
        let p = HairParams::preset("tiny").unwrap();
        let [file, work] = generated_items(&p, "scalp", "hair[0]", 12);
        let actual = crate::ingest::hairgen::write_memory(&p, "tiny", WriterOptions::default()).unwrap().len() as u64;
        // Exact but for the chunk table, which counts the most chunks the writer could cut.
        assert!(file.bytes >= actual && file.bytes <= actual + 3 * 80, "estimate {} vs {actual}", file.bytes);
        assert!(file.setting.contains("hair[0].generate: strands = 300 × points_per_strand = 6"), "{}", file.setting);
        assert_eq!((file.line, work.kind), (12, Kind::HairGeneration));
    }
}
