//! A frame's memory plan: what its settings make it allocate, counted before any work.
//!
//! Input: [`Item`]s — one allocation each, sized from the settings (a light's shadow
//! buffers, the plate, generated hair, the tile rows in flight, …), with the setting
//! that sizes it, its line in the scene file and the [`Stage`]s of the frame during
//! which it is alive. Output: a [`Footprint`] — the items, the peak (the largest sum
//! of the items alive in one stage) and that stage — and [`Footprint::check`] against
//! `--mem-budget` plus [`FIXED_ALLOWANCE`], whose error ([`OverBudget`]) names the
//! file, the largest items with their settings and lines, and what to change.
//!
//! Why a limit beyond the budget: the budget is what the stages that grow with the
//! hair take (sort buffer, records in flight, merge buffers), and they spill to disk
//! rather than grow past it, so the amount of hair never fails a render. What the
//! settings size cannot spill — every shaded point reads a shadow buffer at random,
//! every tile reads the plate — so it is counted up front and refused when its peak
//! exceeds the budget plus a fixed 2 GiB. The allowance lets a tiny budget (1 MiB,
//! to force spills) still render ordinary scenes — the default scene's settings need
//! about 315 MiB at its peak, the shadow pass — and holds some forty 1024² deep
//! opacity views (44 MiB each) whatever the budget. A frame's planned peak is therefore the budget plus the
//! footprint's peak: at most twice the budget plus 2 GiB.
//!
//! Invariants: every item is an upper bound of what the code allocates for it (its
//! estimate says where it is exact, and tests compare the exact ones with the buffers
//! the renderer made); the peak, its stage and the error's order are deterministic
//! (ties keep the order the items were added in).
//!
//! Cost: O(items × stages), O(items log items) for an error.

use serde::Serialize;
use std::fmt;
use std::path::PathBuf;

/// What the settings may allocate at a frame's peak beyond `--mem-budget` (see the
/// module documentation for why there is such an allowance and why 2 GiB).
pub const FIXED_ALLOWANCE: u64 = 2 << 30;

/// Bytes per shadow texel of the depth buffers every shadowed view keeps: the
/// scene's depth, the hair's depth and their minimum, one `f32` each.
pub const SHADOW_DEPTH_BYTES: u64 = 12;
/// Bytes per texel and opacity layer of a finished deep opacity map (one
/// `shadow::opacity::Layer`; a compile-time assertion there keeps them equal).
pub const OPACITY_LAYER_BYTES: u64 = 8;
/// Bytes per texel and opacity layer of the three `f64` sums a view's layers are
/// built from; they live only while that view is drawn.
pub const OPACITY_SUM_BYTES: u64 = 24;

/// The bytes of a batch of hair projected into a light view (`shadow/hair.rs`):
/// 2^20 segments of 32 bytes, held twice while the workers' parts are gathered,
/// and 8 bytes of band bins each (a segment shorter than a band of rows is binned
/// once or twice). A batch may run over by the one chunk that ends it.
pub const SHADOW_BATCH_BYTES: u64 = (1 << 20) * 72;

/// The bytes of the crossings one shadow-pass worker holds for a band of rows
/// (`shadow/hair.rs`): at most 2^21 of 12 bytes.
pub const SHADOW_CROSSING_BYTES: u64 = (1 << 21) * 12;

/// The bytes one shadow view of `resolution`² texels keeps (its depth buffers and,
/// with `layers`, its finished opacity layers), and the bytes it needs on top of
/// that while it is drawn: the layer sums and the hair's own depth buffer, less the
/// composite, which is made only after the sums are freed. Exact for the buffers
/// `shadow::build` allocates per view.
pub fn shadow_view_bytes(resolution: u32, layers: Option<u32>) -> (u64, u64) {
    let texels = u64::from(resolution).pow(2);
    match layers {
        None => (texels * SHADOW_DEPTH_BYTES, 0),
        Some(l) => {
            let l = u64::from(l);
            let kept = texels * (SHADOW_DEPTH_BYTES + l * OPACITY_LAYER_BYTES);
            // While drawn: scene depth and hair depth (8), sums and layers (32 per layer).
            let drawing = texels * (8 + l * (OPACITY_SUM_BYTES + OPACITY_LAYER_BYTES));
            (kept, drawing.saturating_sub(kept))
        }
    }
}

/// The stages of a frame, in order; an item is alive in some of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Loading the scene: hair generated into memory.
    Load,
    /// The depth-only pass of the objects (or the plate read) and the chunk culling.
    Cull,
    /// Every light's shadow buffers built.
    Shadows,
    /// The objects shaded into the plate.
    Plate,
    /// Hair projected into records, sorted within the budget.
    Project,
    /// Tile rows blended and written.
    Blend,
    /// A frame held in memory written to its files (sequences).
    Write,
}

impl Stage {
    pub const ALL: [Stage; 7] =
        [Stage::Load, Stage::Cull, Stage::Shadows, Stage::Plate, Stage::Project, Stage::Blend, Stage::Write];

    fn bit(self) -> u8 {
        1 << self as u8
    }

    /// The stage as a phrase: "in the shadow pass".
    pub fn describe(self) -> &'static str {
        match self {
            Stage::Load => "while the hair is generated",
            Stage::Cull => "in the depth pass",
            Stage::Shadows => "in the shadow pass",
            Stage::Plate => "while the objects are shaded",
            Stage::Project => "while the hair is projected",
            Stage::Blend => "while the rows are blended",
            Stage::Write => "while the frame is written",
        }
    }
}

/// A set of stages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stages(u8);

impl Stages {
    pub fn of(stages: &[Stage]) -> Stages {
        Stages(stages.iter().fold(0, |bits, s| bits | s.bit()))
    }

    /// Every stage from `first` to `last`, both included.
    pub fn from_to(first: Stage, last: Stage) -> Stages {
        Stages::of(&Stage::ALL.iter().copied().filter(|s| (first..=last).contains(s)).collect::<Vec<_>>())
    }

    pub fn contains(self, stage: Stage) -> bool {
        self.0 & stage.bit() != 0
    }
}

impl Serialize for Stages {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(Stage::ALL.iter().filter(|st| self.contains(**st)))
    }
}

/// What an item is, which also says what to change when it is too big.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A light's shadow views: depth buffers and opacity layers.
    ShadowBuffers,
    /// The largest view's layer sums while it is drawn, and a batch of projected hair.
    ShadowScratch,
    /// A shadow view copied for `--shadow-maps`.
    ShadowMapFiles,
    /// A hair layer's segment file generated into memory.
    GeneratedHair,
    /// The segment-file writer's window while hair is generated.
    HairGeneration,
    /// The plate: colour and depth of every pixel.
    Plate,
    /// A plate EXR's channels while it is read.
    PlateRead,
    /// The objects' depth for culling.
    SceneDepth,
    /// The plate shading's per-band scratch.
    PlateShading,
    /// Per-tile tables of the cull and the sort.
    TileTables,
    /// Record batches being filled, and groups of points being shaded, by the
    /// project workers.
    RecordBatches,
    /// Tile rows being blended, waiting for the writer, or in the writers.
    RowsInFlight,
    /// Every blend worker's tile buffers.
    BlendTiles,
    /// The finished frame held in memory.
    FrameInMemory,
    /// A motion-blurred frame's sums of its sub-frames.
    BlurAccumulator,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::ShadowBuffers => "shadow buffers",
            Kind::ShadowScratch => "shadow pass scratch",
            Kind::ShadowMapFiles => "--shadow-maps copy",
            Kind::GeneratedHair => "generated hair in memory",
            Kind::HairGeneration => "hair generator's window",
            Kind::Plate => "plate (colour and depth)",
            Kind::PlateRead => "plate channels being read",
            Kind::SceneDepth => "objects' depth pass",
            Kind::PlateShading => "plate shading bands",
            Kind::TileTables => "per-tile tables",
            Kind::RecordBatches => "record batches and shading groups being filled",
            Kind::RowsInFlight => "tile rows in flight",
            Kind::BlendTiles => "blend workers' tiles",
            Kind::FrameInMemory => "frame in memory",
            Kind::BlurAccumulator => "motion blur's sums of the sub-frames",
        }
    }

    /// What to change to make this item smaller.
    fn advice(self) -> &'static str {
        match self {
            Kind::ShadowBuffers | Kind::ShadowScratch | Kind::ShadowMapFiles => {
                "lower `shadow.resolution` or `shadow.layers`, use fewer shadowed lights (`shadow.enabled = false`), or raise --mem-budget"
            }
            Kind::GeneratedHair | Kind::HairGeneration => {
                "generate fewer strands or points, or write them once with `hairgen -o hair.hsf` and name that file (`file = \"hair.hsf\"`: read from disk as needed), or raise --mem-budget"
            }
            Kind::Plate
            | Kind::PlateRead
            | Kind::SceneDepth
            | Kind::PlateShading
            | Kind::FrameInMemory
            | Kind::BlurAccumulator => {
                "render a smaller image (`[camera] width`/`height`, --width/--height, or a smaller --plate), or raise --mem-budget"
            }
            Kind::TileTables => "use a larger --tile-size, or raise --mem-budget",
            Kind::RecordBatches | Kind::RowsInFlight | Kind::BlendTiles => {
                "use fewer --threads or a smaller --tile-size, or raise --mem-budget"
            }
        }
    }
}

/// One allocation the settings size.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Item {
    pub kind: Kind,
    /// Whose it is (``light `key` ``, ``hair layer `scalp` ``), or empty.
    pub owner: String,
    /// The setting that sizes it, as written (`shadow.resolution = 16384, 4 opacity layers`).
    pub setting: String,
    /// Its table's line in the scene file; 0 when it has none.
    pub line: usize,
    pub bytes: u64,
    pub stages: Stages,
}

impl Item {
    pub fn new(kind: Kind, stages: Stages, bytes: u64, setting: impl Into<String>) -> Item {
        Item { kind, owner: String::new(), setting: setting.into(), line: 0, bytes, stages }
    }

    pub fn owned_by(mut self, owner: impl Into<String>, line: usize) -> Item {
        self.owner = owner.into();
        self.line = line;
        self
    }
}

impl fmt::Display for Item {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "line {}: ", self.line)?;
        }
        if !self.owner.is_empty() {
            write!(f, "{}: ", self.owner)?;
        }
        write!(f, "{}", self.kind.name())?;
        if !self.setting.is_empty() {
            write!(f, " ({})", self.setting)?;
        }
        Ok(())
    }
}

/// Every item of a frame (or of a scene being loaded) and their peak.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Footprint {
    /// The scene file the settings come from (or the hair file, or `<default scene>`).
    pub file: PathBuf,
    pub items: Vec<Item>,
    /// The largest sum of the items alive in one stage.
    pub peak_bytes: u64,
    /// The first stage with that sum.
    pub peak_stage: Stage,
}

impl Footprint {
    pub fn new(file: impl Into<PathBuf>, items: Vec<Item>) -> Footprint {
        let alive = |stage: Stage| -> u64 {
            items.iter().filter(|i| i.stages.contains(stage)).fold(0u64, |sum, i| sum.saturating_add(i.bytes))
        };
        // `max_by_key` keeps the last maximum; reversed, the first stage wins a tie.
        let (peak_stage, peak_bytes) =
            Stage::ALL.iter().rev().map(|&s| (s, alive(s))).max_by_key(|&(_, b)| b).expect("there are stages");
        Footprint { file: file.into(), items, peak_bytes, peak_stage }
    }

    /// What the settings may take with `budget`: the budget plus [`FIXED_ALLOWANCE`].
    pub fn limit(budget: u64) -> u64 {
        budget.saturating_add(FIXED_ALLOWANCE)
    }

    /// `Err` when the peak exceeds [`Footprint::limit`] of `budget`.
    pub fn check(&self, budget: u64) -> Result<(), Box<OverBudget>> {
        let limit = Footprint::limit(budget);
        if self.peak_bytes <= limit {
            return Ok(());
        }
        let mut items: Vec<Item> = self.items.iter().filter(|i| i.stages.contains(self.peak_stage)).cloned().collect();
        // Stable: equal items keep the order they were added in.
        items.sort_by_key(|i| std::cmp::Reverse(i.bytes));
        Err(Box::new(OverBudget {
            file: self.file.clone(),
            peak: self.peak_bytes,
            stage: self.peak_stage,
            budget,
            limit,
            items,
        }))
    }

    /// The largest items alive at the peak, for a one-line summary (`hairblend info`).
    pub fn largest(&self, n: usize) -> Vec<&Item> {
        let mut items: Vec<&Item> = self.items.iter().filter(|i| i.stages.contains(self.peak_stage)).collect();
        items.sort_by_key(|i| std::cmp::Reverse(i.bytes));
        items.truncate(n);
        items
    }
}

/// Settings that need more memory than the budget and the allowance hold.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct OverBudget {
    pub file: PathBuf,
    pub peak: u64,
    pub stage: Stage,
    pub budget: u64,
    pub limit: u64,
    /// The items alive at the peak, largest first.
    pub items: Vec<Item>,
}

/// Groups of items listed in an [`OverBudget`] message; the rest are summed.
const LISTED: usize = 4;

impl fmt::Display for OverBudget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: the scene's settings need {} of memory {}, more than the {} allowed (--mem-budget {} plus {} for what the settings size); refused before any work. The largest:",
            self.file.display(),
            size(self.peak),
            self.stage.describe(),
            size(self.limit),
            size(self.budget),
            size(FIXED_ALLOWANCE),
        )?;
        // Items of one kind (a thousand lights' buffers) read as one line: their sum,
        // their count and the largest of them.
        let mut groups: Vec<(Kind, u64, Vec<&Item>)> = Vec::new();
        for item in &self.items {
            match groups.iter_mut().find(|g| g.0 == item.kind) {
                Some(g) => {
                    g.1 = g.1.saturating_add(item.bytes);
                    g.2.push(item);
                }
                None => groups.push((item.kind, item.bytes, vec![item])),
            }
        }
        // Stable: equal groups keep the order of their largest items.
        groups.sort_by_key(|g| std::cmp::Reverse(g.1));
        for (_, bytes, items) in groups.iter().take(LISTED) {
            match items.as_slice() {
                [one] => write!(f, "\n  {:>10}  {one}", size(*bytes))?,
                [first, ..] => write!(
                    f,
                    "\n  {:>10}  {} items, the largest {}: {first}",
                    size(*bytes),
                    items.len(),
                    size(first.bytes)
                )?,
                [] => unreachable!("a group has an item"),
            }
        }
        let rest = &groups[groups.len().min(LISTED)..];
        if !rest.is_empty() {
            let bytes = rest.iter().fold(0u64, |s, g| s.saturating_add(g.1));
            let names: Vec<&str> = rest.iter().map(|g| g.0.name()).collect();
            write!(f, "\n  {:>10}  also: {}", size(bytes), names.join(", "))?;
        }
        if let Some((kind, ..)) = groups.first() {
            write!(f, "\nTo fit: {}", kind.advice())?;
        }
        Ok(())
    }
}

/// A size for people: bytes in binary units, one decimal (`44.0 MiB`).
pub fn size(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut value = bytes as f64 / 1024.0;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    format!("{value:.1} {}", UNITS[unit])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(kind: Kind, stages: &[Stage], bytes: u64) -> Item {
        Item::new(kind, Stages::of(stages), bytes, "")
    }

    #[test]
    fn the_peak_is_the_largest_sum_of_what_lives_in_one_stage() {
        let f = Footprint::new(
            "s.toml",
            vec![
                item(Kind::ShadowBuffers, &[Stage::Shadows, Stage::Plate, Stage::Project, Stage::Blend], 100),
                item(Kind::ShadowScratch, &[Stage::Shadows], 50),
                item(Kind::Plate, &[Stage::Plate, Stage::Project, Stage::Blend], 30),
                item(Kind::RowsInFlight, &[Stage::Blend], 10),
            ],
        );
        // Shadows: 150; blend: 140.
        assert_eq!((f.peak_bytes, f.peak_stage), (150, Stage::Shadows));
        let g = Footprint::new("s.toml", vec![item(Kind::Plate, &Stage::ALL, 7)]);
        assert_eq!((g.peak_bytes, g.peak_stage), (7, Stage::Load), "a tie goes to the first stage");
    }

    #[test]
    fn over_the_limit_the_error_lists_the_largest_items_with_their_lines() {
        let lights: Vec<Item> = (0..6)
            .map(|i| {
                Item::new(
                    Kind::ShadowBuffers,
                    Stages::of(&[Stage::Shadows]),
                    (10 + i) << 30,
                    "shadow.resolution = 16384",
                )
                .owned_by(format!("light `l{i}`"), 2 + 7 * i as usize)
            })
            .collect();
        let f = Footprint::new("scene.toml", lights);
        assert!(f.check(1 << 50).is_ok());
        let e = f.check(1 << 30).unwrap_err().to_string();
        assert!(e.starts_with("scene.toml: the scene's settings need 75.0 GiB of memory in the shadow pass, more than the 3.0 GiB allowed (--mem-budget 1.0 GiB plus 2.0 GiB"), "{e}");
        let listed = "\n    75.0 GiB  6 items, the largest 15.0 GiB: line 37: light `l5`: shadow buffers (shadow.resolution = 16384)";
        assert!(e.contains(listed), "{e}");
        assert!(e.contains("lower `shadow.resolution`"), "{e}");
    }

    #[test]
    fn shadow_views_count_their_buffers_and_drawing_scratch() {
        // 1024² texels: 12 bytes of depth and 8 per layer kept; 92 more while drawn.
        assert_eq!(shadow_view_bytes(1024, Some(4)), (1024 * 1024 * 44, 1024 * 1024 * 92));
        assert_eq!(shadow_view_bytes(1024, None), (1024 * 1024 * 12, 0));
    }

    #[test]
    fn sizes_read_in_binary_units() {
        assert_eq!(size(512), "512 B");
        assert_eq!(size(44 << 20), "44.0 MiB");
        assert_eq!(size(3 << 30), "3.0 GiB");
        assert_eq!(size(u64::MAX), "16.0 EiB");
    }
}
