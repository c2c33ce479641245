//! Whole sequences: one conversion per frame, from `{frame}` patterns.
//!
//! Input: a [`ConvertRequest`] whose inputs hold `{frame}` fields (the
//! [`FramePattern`] syntax: `{frame}`, `{frame:04}`, `{{`/`}}` literal braces), or
//! whose `frames` is set (`N`, `A-B`, `A-B:STEP`). The frames are `frames` when
//! given, else every frame the first patterned input finds on disk
//! ([`FramePattern::scan`]). Output: [`ConvertPlan::Sequence`], one
//! [`ConvertSettings`] per frame, whose output is the output pattern at that frame;
//! several input patterns merge, frame by frame, into that frame's file.
//!
//! Invariants: the whole plan is checked before any file is written — every
//! pattern parses, every frame's input exists (the error names the frame and the
//! path), every option is valid and every input's format is detected — so a typo
//! or a hole in a cache costs nothing. Before the first frame converts, every
//! frame's output folder is made when missing and checked to take a file
//! ([`Destinations`]). Each frame's file is written under a temporary name and
//! renamed when whole (as a single conversion is), so a failure at frame k leaves
//! frames before k complete and nothing of frame k; a folder the run made that is
//! still empty then is removed again.
//!
//! A request with no `{frame` in any input and no `frames` is a single conversion
//! of the paths exactly as typed (braces and all), as before sequences existed.
//!
//! Cost: planning reads one folder (when scanning) and the first bytes of every
//! input (format detection); converting is one [`convert`](super::convert) per frame.

use super::{ConvertError, ConvertReport, ConvertRequest, ConvertSettings, convert_checked, settings_error};
use crate::animation::pattern::{FramePattern, FrameRange, expand_sequence};
use crate::files::destination::Destinations;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a request asks for: one conversion, or one per frame.
#[derive(Clone, Debug)]
pub enum ConvertPlan {
    Single(ConvertSettings),
    Sequence(Vec<FrameConversion>),
}

/// One frame of a sequence.
#[derive(Clone, Debug)]
pub struct FrameConversion {
    pub frame: u32,
    pub settings: ConvertSettings,
}

/// An input holding this makes the request a sequence. (So does the literal
/// `{{frame}}`; it parses to no field, and then the frames must come from `--frames`.)
const FIELD: &str = "{frame";

impl ConvertPlan {
    /// Validates the request and, for a sequence, expands and checks every frame.
    pub fn from_request(req: &ConvertRequest) -> Result<ConvertPlan, ConvertError> {
        let patterned = req.inputs.iter().any(|p| p.to_string_lossy().contains(FIELD));
        if req.frames.is_none() && !patterned {
            if req.output.to_string_lossy().contains(FIELD) {
                return Err(settings_error(format!(
                    "{}: the output holds {{frame}} but no input does: give --frames, or a {{frame}} pattern as input",
                    req.output.display()
                )));
            }
            return Ok(ConvertPlan::Single(ConvertSettings::from_request(req)?));
        }
        if req.inputs.is_empty() {
            return Err(settings_error("no input files"));
        }
        let inputs: Vec<FramePattern> = req.inputs.iter().map(|p| pattern(p)).collect::<Result<_, _>>()?;
        // The pattern's extension is every frame's: refused once, naming the pattern.
        crate::files::destination::check_name("-o", &req.output, Some(super::HSF_NAME))?;
        let output = pattern(&req.output)?;
        let frames = frames(req.frames.as_deref(), &inputs)?;
        // Per input pattern, each frame's (input, output) pair; every input checked to exist.
        let mut per_input = Vec::with_capacity(inputs.len());
        for input in &inputs {
            per_input.push(expand_sequence(input, &output, frames.iter().copied())?);
        }
        let mut plan = Vec::with_capacity(frames.len());
        for (k, &frame) in frames.iter().enumerate() {
            let request = ConvertRequest {
                inputs: per_input.iter().map(|items| items[k].input.clone()).collect(),
                output: per_input[0][k].output.clone(),
                frames: None,
                ..req.clone()
            };
            let settings = ConvertSettings::from_request(&request).map_err(|e| in_frame(frame, e))?;
            plan.push(FrameConversion { frame, settings });
        }
        Ok(ConvertPlan::Sequence(plan))
    }
}

/// A path as a frame pattern; the error names the path and the byte.
fn pattern(path: &Path) -> Result<FramePattern, ConvertError> {
    let Some(text) = path.to_str() else {
        return Err(settings_error(format!("{}: a frame pattern must be UTF-8", path.display())));
    };
    FramePattern::parse(text).map_err(|e| settings_error(e.to_string()))
}

/// The frames to convert: `--frames`, else every frame the first patterned input has.
fn frames(range: Option<&str>, inputs: &[FramePattern]) -> Result<Vec<u32>, ConvertError> {
    if let Some(text) = range {
        let range: FrameRange = text.parse().map_err(|e| settings_error(format!("--frames: {e}")))?;
        return Ok(range.frames().collect());
    }
    let Some(first) = inputs.iter().find(|p| p.has_frame()) else {
        return Err(settings_error("no input holds {frame}: give --frames"));
    };
    let found = first.scan().map_err(|e| settings_error(format!("`{first}`: {e}")))?;
    if found.is_empty() {
        return Err(settings_error(format!("`{first}`: no file matches this pattern")));
    }
    Ok(found.into_iter().map(|(frame, _)| frame).collect())
}

fn in_frame(frame: u32, source: ConvertError) -> ConvertError {
    ConvertError::Frame { frame, source: Box::new(source) }
}

/// What a sequence conversion did, frame by frame.
#[derive(Clone, Debug)]
pub struct SequenceReport {
    /// Each frame with its output file and its report, in frame order.
    pub frames: Vec<(u32, PathBuf, ConvertReport)>,
    pub seconds: f64,
}

/// Converts every frame of `plan` in order, calling `done` after each; stops at
/// the first failure, whose error names the frame.
pub fn convert_sequence(
    plan: &[FrameConversion],
    done: &mut dyn FnMut(&FrameConversion, &ConvertReport),
) -> Result<SequenceReport, ConvertError> {
    let start = Instant::now();
    // Finished frames stay when a later one fails: they are whole, and converting
    // the rest again is the remedy.
    let mut outputs = Destinations::new();
    for job in plan {
        outputs.kept_file("-o", &job.settings.output).map_err(|e| in_frame(job.frame, e.into()))?;
    }
    let mut frames = Vec::with_capacity(plan.len());
    // A radius chosen from the first frame holds for every frame: chosen per
    // frame, it would change with the simulation and the strands would flicker.
    let mut chosen = None;
    for job in plan {
        let mut settings = job.settings.clone();
        if settings.default_radius.is_none() {
            settings.default_radius = chosen;
        }
        let report = convert_checked(&settings).map_err(|e| in_frame(job.frame, e))?;
        if let Some((r, _)) = report.chosen_radius {
            chosen = Some(r);
        }
        done(job, &report);
        frames.push((job.frame, job.settings.output.clone(), report));
    }
    outputs.keep();
    Ok(SequenceReport { frames, seconds: start.elapsed().as_secs_f64() })
}

/// One line for a converted frame.
pub fn frame_line(job: &FrameConversion, report: &ConvertReport) -> String {
    let inputs: Vec<String> = job.settings.inputs.iter().map(|(p, _)| p.display().to_string()).collect();
    format!(
        "frame {}: {} -> {}: {} strands, {} points, {} bytes, {:.3} s",
        job.frame,
        inputs.join(" + "),
        job.settings.output.display(),
        report.strands,
        report.points,
        report.output_bytes,
        report.seconds
    )
}

impl fmt::Display for SequenceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sum = |g: fn(&ConvertReport) -> u64| self.frames.iter().map(|(_, _, r)| g(r)).sum::<u64>();
        writeln!(f, "frames           {}", self.frames.len())?;
        writeln!(f, "strands          {}", sum(|r| r.strands))?;
        writeln!(f, "points           {}", sum(|r| r.points))?;
        writeln!(f, "dropped strands  {} (fewer than 2 points)", sum(|r| r.dropped_strands))?;
        writeln!(f, "output bytes     {}", sum(|r| r.output_bytes))?;
        if let Some((r, scale)) = self.frames.iter().find_map(|(_, _, r)| r.chosen_radius.as_ref()) {
            let why = super::radius_reason(scale);
            writeln!(f, "radius chosen    {r} for every frame (from the first frame: {why})")?;
        }
        writeln!(f, "time             {:.3} s", self.seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(dir: &Path, input: &str, output: &str, frames: Option<&str>) -> ConvertRequest {
        ConvertRequest {
            inputs: vec![dir.join(input)],
            output: dir.join(output),
            frames: frames.map(str::to_string),
            ..Default::default()
        }
    }

    fn write_frames(dir: &Path, frames: &[u32]) {
        for f in frames {
            std::fs::write(dir.join(format!("h.{f:04}.txt")), "0 0 0\n0 1 0\n").unwrap();
        }
    }

    fn outputs(plan: &ConvertPlan) -> Vec<(u32, String)> {
        let ConvertPlan::Sequence(items) = plan else { panic!("not a sequence") };
        let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
        items.iter().map(|j| (j.frame, name(&j.settings.output))).collect()
    }

    #[test]
    fn frames_come_from_the_range_or_from_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        write_frames(dir.path(), &[2, 1, 3]);
        let scanned = ConvertPlan::from_request(&request(dir.path(), "h.{frame:04}.txt", "o.{frame}.hsf", None));
        let want = vec![(1, "o.1.hsf".to_string()), (2, "o.2.hsf".into()), (3, "o.3.hsf".into())];
        assert_eq!(outputs(&scanned.unwrap()), want);
        let ranged = request(dir.path(), "h.{frame:04}.txt", "o.{frame:02}.hsf", Some("2-3"));
        assert_eq!(
            outputs(&ConvertPlan::from_request(&ranged).unwrap()),
            [(2, "o.02.hsf".into()), (3, "o.03.hsf".into())]
        );
    }

    #[test]
    fn holes_and_bad_patterns_are_refused_before_work() {
        let dir = tempfile::tempdir().unwrap();
        write_frames(dir.path(), &[1, 3]);
        let err = |r: ConvertRequest| ConvertPlan::from_request(&r).unwrap_err().to_string();
        let e = err(request(dir.path(), "h.{frame:04}.txt", "o.{frame}.hsf", Some("1-3")));
        assert!(e.contains("frame 2") && e.contains("h.0002.txt"), "{e}");
        let e = err(request(dir.path(), "h.{frame:04}.txt", "o.hsf", Some("1-3")));
        assert!(e.contains("o.hsf") && e.contains("names one file"), "{e}");
        assert!(err(request(dir.path(), "h.{frame:4}.txt", "o.{frame}.hsf", None)).contains("unknown field"));
        assert!(err(request(dir.path(), "h.{frame}.txt", "o.{frame}.hsf", Some("3-1"))).contains("--frames"));
        assert!(err(request(dir.path(), "x.{frame}.txt", "o.{frame}.hsf", None)).contains("no file matches"));
        assert!(err(request(dir.path(), "h.0001.txt", "o.{frame}.hsf", None)).contains("--frames"));
        assert_eq!(dir.path().read_dir().unwrap().count(), 2, "refusing writes nothing");
    }

    #[test]
    fn a_plain_request_is_one_conversion_of_the_paths_as_typed() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a{b}.txt"), "0 0 0\n0 1 0\n").unwrap();
        let plan = ConvertPlan::from_request(&request(dir.path(), "a{b}.txt", "o.hsf", None)).unwrap();
        let ConvertPlan::Single(s) = plan else { panic!("a single conversion") };
        assert_eq!(s.inputs[0].0, dir.path().join("a{b}.txt"));
    }
}
