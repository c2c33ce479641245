//! How a render fails, by cause ([`RenderError`]), and the cancellation check the
//! stages make between chunks and rows ([`check`]).
//!
//! A shared home below the stages: `project` and the orchestrator both return these
//! errors, so the type cannot live in the orchestrator without a stage importing it.

use crate::cancel::CancelToken;
use crate::image::ImageError;
use crate::render::spill::SpillError;
use crate::render::tiles::TooManyTiles;

/// An error rendering a frame.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Hair(#[from] crate::ingest::format::FormatError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("sort spill: {0}")]
    Spill(#[from] SpillError),
    #[error(transparent)]
    Budget(#[from] crate::memory::BudgetTooSmall),
    /// The render's worker pool could not be started.
    #[error("cannot start {threads} threads: {source}")]
    ThreadPool { threads: usize, source: rayon::ThreadPoolBuildError },
    /// A stage's own thread panicked (`stage` names it: "sorter").
    #[error("the {stage} thread panicked")]
    WorkerPanicked { stage: &'static str },
    /// The blend workers ended before every row was blended.
    #[error("blend workers stopped early")]
    BlendStopped,
    #[error("interrupted")]
    Interrupted,
    #[error(transparent)]
    Tiles(#[from] TooManyTiles),
    /// The region or part asked for does not fit the frame.
    #[error(transparent)]
    Crop(#[from] crate::image::region::CropError),
    /// What the scene and the settings would allocate exceeds the budget plus its
    /// allowance (checked before any work; the error lists the largest items).
    #[error(transparent)]
    Memory(#[from] Box<crate::memory::plan::OverBudget>),
}

/// `Err(Interrupted)` once `cancel` is cancelled.
#[inline]
pub fn check(cancel: &CancelToken) -> Result<(), RenderError> {
    if cancel.is_cancelled() { Err(RenderError::Interrupted) } else { Ok(()) }
}
