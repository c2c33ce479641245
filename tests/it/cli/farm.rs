//! The README's recipes for sequences and render farms, run as written: the Slurm
//! script (`scripts/slurm_frames.sh`, also shown in the README) under the
//! variables an array task gets, the `xargs` line and the sequence commands; and
//! what the `--log` of such runs holds (run ids, frames not attempted).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::common::sequence_logs::{assert_same_files, log_lines, statuses};
use crate::common::{files_in, hairblend, signal, wait_for};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn readme() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap()
}

/// The fenced block of the README that opens with `opening` (its first line after the fence).
fn readme_block(opening: &str) -> String {
    let text = readme();
    let at = text.find(&format!("```sh\n{opening}")).unwrap_or_else(|| panic!("no block opening {opening:?}"));
    let body = &text[at + "```sh\n".len()..];
    body[..body.find("```").unwrap()].to_string()
}

/// A folder holding `hairblend` (a link to the built binary), for `PATH`, as a
/// farm node's installation would.
fn bin_dir(dir: &Path) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_hairblend"), bin.join("hairblend")).unwrap();
    bin
}

fn path_with(bin: &Path) -> String {
    format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default())
}

/// A 240-frame shot small enough to render whole in a test: 8×8 pixels, a
/// turning camera, tiny generated hair, one shadowed light.
fn tiny_shot(size: u32, end: u32) -> String {
    format!(
        r#"
[animation]
start = 1
end = {end}
[camera]
target = [0.0, -0.03, 0.0]
fov_y_deg = 40.0
width = {size}
height = {size}
[camera.animate.origin]
keys = [{{ frame = 1, value = [0.0, 0.05, 0.6] }}, {{ frame = {end}, value = [0.6, 0.05, 0.0] }}]
[[light]]
name = "key"
type = "directional"
direction = [-0.4, -0.7, -0.6]
intensity = [2.0, 2.0, 2.0]
shadow = {{ resolution = 16 }}
[[hair]]
generate = {{ preset = "tiny" }}
[[object]]
name = "head"
type = "sphere"
radius = 0.09
"#
    )
}

fn exr_names(frames: impl IntoIterator<Item = u32>) -> Vec<String> {
    frames.into_iter().map(|f| format!("shot.{f:04}.exr")).collect()
}

/// Runs the Slurm script as Slurm runs an array task: `bash` on the script, in
/// the `--chdir` folder, with the task's variables (`cpus`: `--cpus-per-task`).
fn slurm_task(script: &Path, chdir: &Path, path: &str, task: u32, cpus: Option<u32>, submit: &Path) -> String {
    let mut cmd = Command::new("bash");
    cmd.arg(script)
        .current_dir(chdir)
        .env("PATH", path)
        .env("SLURM_JOB_ID", (5000 + task).to_string())
        .env("SLURM_ARRAY_JOB_ID", "4999")
        .env("SLURM_ARRAY_TASK_ID", task.to_string())
        .env("SLURM_ARRAY_TASK_MIN", "0")
        .env("SLURM_ARRAY_TASK_MAX", "23")
        .env("SLURM_SUBMIT_DIR", submit)
        .env_remove("SLURM_CPUS_PER_TASK");
    if let Some(n) = cpus {
        cmd.env("SLURM_CPUS_PER_TASK", n.to_string());
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "task {task}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn the_slurm_script_is_the_readmes_and_sbatch_reads_its_header() {
    let script = std::fs::read_to_string(Path::new(ROOT).join("scripts/slurm_frames.sh")).unwrap();
    assert!(readme().contains(&format!("```bash\n{script}```")), "README shows scripts/slurm_frames.sh, unchanged");
    assert!(script.starts_with("#!/bin/bash\n"), "sbatch refuses a script without #!");
    // sbatch reads #SBATCH lines only until the first command.
    let header: Vec<&str> = script.lines().skip(1).take_while(|l| l.starts_with('#') || l.is_empty()).collect();
    let directives: Vec<&str> = header.iter().filter_map(|l| l.strip_prefix("#SBATCH ")).collect();
    assert!(directives.contains(&"--array=0-23"), "{directives:?}");
    assert!(directives.iter().any(|d| d.strip_prefix("--cpus-per-task=").is_some_and(|n| n.parse::<u32>().is_ok())));
    let chdir = directives.iter().find_map(|d| d.strip_prefix("--chdir=")).expect("a --chdir");
    assert!(chdir.starts_with('/'), "--chdir must be absolute (a relative one is taken from sbatch's folder)");
    let after = script.lines().skip(1 + header.len()).collect::<Vec<_>>().join("\n");
    assert!(!after.contains("#SBATCH"), "a directive after the first command is ignored by sbatch");
    assert!(script.contains(r#"--threads "${SLURM_CPUS_PER_TASK:-1}""#));
}

#[test]
fn the_slurm_tasks_cover_every_frame_once_with_their_cpus_as_threads() {
    // A stand-in `hairblend` that records its arguments: all 24 tasks in a blink.
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    let stub = bin.join("hairblend");
    std::fs::write(&stub, "#!/bin/sh\nprintf '%s\\n' \"$@\"\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).unwrap();
    let script = Path::new(ROOT).join("scripts/slurm_frames.sh");
    let mut covered = Vec::new();
    for task in 0..24 {
        let cpus = (task % 3 != 0).then_some(task % 5 + 1);
        let args: Vec<String> = slurm_task(&script, dir.path(), &path_with(&bin), task, cpus, dir.path())
            .lines()
            .map(String::from)
            .collect();
        let value = |flag: &str| args[args.iter().position(|a| a == flag).unwrap() + 1].clone();
        assert_eq!(value("--threads"), cpus.unwrap_or(1).to_string(), "task {task}");
        assert_eq!(value("--log"), format!("logs/shot.{task}.jsonl"));
        assert_eq!(value("-o"), "out/shot.{frame:04}.exr", "the pattern reaches hairblend unexpanded");
        let (a, b) =
            value("--frames").split_once('-').map(|(a, b)| (a.parse::<u32>().unwrap(), b.parse().unwrap())).unwrap();
        covered.extend(a..=b);
    }
    assert_eq!(covered, (1..=240).collect::<Vec<_>>(), "frames 1-240, each once, in task order");
}

#[test]
fn slurm_array_tasks_render_the_same_bytes_as_one_run_and_a_rerun_task_logs_two_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (shot, elsewhere) = (dir.path().join("shot"), dir.path().join("elsewhere"));
    std::fs::create_dir_all(&shot).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::write(shot.join("shot.toml"), tiny_shot(8, 240)).unwrap();
    let path = path_with(&bin_dir(dir.path()));
    let script = Path::new(ROOT).join("scripts/slurm_frames.sh");
    // Submitted from `elsewhere`; --chdir puts the task in the shot's folder.
    slurm_task(&script, &shot, &path, 0, Some(2), &elsewhere);
    slurm_task(&script, &shot, &path, 1, None, &elsewhere);
    assert!(files_in(&elsewhere).is_empty(), "nothing lands in the submit folder");
    assert_eq!(files_in(&shot.join("out")), exr_names(1..=20));
    assert_eq!(files_in(&shot.join("logs")), ["shot.0.jsonl", "shot.1.jsonl"]);
    // The threads each task was given (the log's stats say what the render used).
    for (task, threads) in [(0, 2), (1, 1)] {
        let lines = log_lines(&shot.join(format!("logs/shot.{task}.jsonl")));
        assert_eq!(lines.len(), 11, "10 frames and a summary");
        assert!(lines[..10].iter().all(|l| l["stats"]["threads"] == threads), "task {task}");
    }
    // One local run of the same frames gives the same bytes.
    let o = hairblend()
        .current_dir(&shot)
        .args(["render", "shot.toml", "--frames", "1-20", "-o", "local/shot.{frame:04}.exr", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_files(&shot.join("out"), &shot.join("local"), &exr_names(1..=20));

    // Task 0 run again (a requeue): its log now holds two runs, told apart by `run`.
    slurm_task(&script, &shot, &path, 0, Some(2), &elsewhere);
    let lines = log_lines(&shot.join("logs/shot.0.jsonl"));
    assert_eq!(lines.len(), 22);
    let mut runs: BTreeMap<String, Vec<&serde_json::Value>> = BTreeMap::new();
    for l in &lines {
        runs.entry(l["run"].as_str().expect("every line names its run").to_string()).or_default().push(l);
    }
    assert_eq!(runs.len(), 2, "{:?}", runs.keys());
    let (first, second) = (lines[0]["run"].as_str().unwrap(), lines[21]["run"].as_str().unwrap());
    assert_ne!(first, second);
    assert!(lines[..11].iter().all(|l| l["run"] == first) && lines[11..].iter().all(|l| l["run"] == second));
    for (run, status) in [(first, "rendered"), (second, "skipped")] {
        let of_run = &runs[run];
        let summary = of_run.last().unwrap();
        assert_eq!(summary["summary"], true);
        assert_eq!(summary[status], 10, "{run}: {summary}");
        assert!(of_run[..10].iter().all(|l| l["status"] == status), "{run}");
    }
}

#[test]
fn the_readmes_sequence_commands_and_xargs_recipe_run_as_written_and_agree() {
    let dir = tempfile::tempdir().unwrap();
    let path = path_with(&bin_dir(dir.path()));
    let sh = |cwd: &Path, script: &str| {
        let o = Command::new("sh").arg("-c").arg(script).current_dir(cwd).env("PATH", &path).output().unwrap();
        assert!(o.status.success(), "{script}\n{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let commands = readme_block("hairblend render shot.toml --frames 1-240 ");
    let commands: Vec<&str> = commands.lines().collect();
    assert_eq!(commands.len(), 3, "{commands:?}");
    let (one, farm) = (dir.path().join("one"), dir.path().join("farm"));
    for d in [&one, &farm] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("shot.toml"), tiny_shot(8, 240)).unwrap();
    }
    let text = tiny_shot(8, 240);
    let still = text[..text.find("[animation]").unwrap()].to_string()
        + &text[text.find("[camera]").unwrap()..text.find("[camera.animate.origin]").unwrap()]
        + "origin = [0.0, 0.05, 0.6]\n"
        + &text[text.find("[[light]]").unwrap()..];
    std::fs::write(one.join("still.toml"), still).unwrap();

    // 1: the whole shot, with PNGs and a log.
    sh(&one, commands[0]);
    let out = one.join("out");
    let mut want: Vec<String> =
        (1..=240).flat_map(|f| [format!("shot.{f:04}.exr"), format!("shot.{f:04}.png")]).collect();
    want.push("shot.jsonl".into());
    want.sort();
    assert_eq!(files_in(&out), want);
    let lines = log_lines(&out.join("shot.jsonl"));
    assert_eq!(statuses(&lines), (1..=240).map(|f| (f, "rendered".to_string())).collect::<Vec<_>>());
    assert_eq!(lines.last().unwrap()["success"], true);
    // 2: every 10th frame again — the same bytes.
    let before: Vec<Vec<u8>> =
        (1..=240).step_by(10).map(|f| std::fs::read(out.join(&exr_names([f])[0])).unwrap()).collect();
    let stdout = sh(&one, commands[1]);
    assert_eq!(stdout.lines().filter(|l| l.starts_with("frame ") && l.contains("rendered")).count(), 24, "{stdout}");
    assert!(stdout.contains("frame 231 (24/24): rendered"), "{stdout}");
    for (i, f) in (1..=240).step_by(10).enumerate() {
        assert!(std::fs::read(out.join(&exr_names([f])[0])).unwrap() == before[i], "frame {f}");
    }
    // 3: a still scene, the same image 24 times.
    sh(&one, commands[2]);
    let first = std::fs::read(out.join("f.1.exr")).unwrap();
    for f in 2..=24 {
        assert!(std::fs::read(out.join(format!("f.{f}.exr"))).unwrap() == first, "f.{f}.exr");
    }

    // The xargs recipe: 20 ranges of 12 frames, 4 at a time — the same files.
    let recipe = readme_block("# One machine");
    assert!(recipe.contains("xargs -P 4"), "{recipe}");
    sh(&farm, &recipe);
    assert_eq!(files_in(&farm.join("out")), exr_names(1..=240));
    assert_same_files(&out, &farm.join("out"), &exr_names(1..=240));
}

/// A `frames`-frame scene whose hair is a per-frame cache, with frame `broken`'s
/// file not a segment file (found only when that frame is read).
fn scene_with_a_broken_frame(dir: &Path, frames: u32, broken: u32) -> PathBuf {
    let cache = dir.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let bytes = crate::common::tiny_hair();
    for f in 1..=frames {
        std::fs::write(cache.join(format!("hair.{f:04}.hsf")), if f == broken { &b"not hair"[..] } else { bytes })
            .unwrap();
    }
    let text = tiny_shot(8, frames).replace("generate = { preset = \"tiny\" }", "file = \"cache/hair.{frame:04}.hsf\"");
    let scene = dir.join("shot.toml");
    std::fs::write(&scene, text).unwrap();
    scene
}

#[test]
fn a_run_stopped_by_a_failing_frame_logs_the_frames_after_it_as_not_attempted() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with_a_broken_frame(dir.path(), 6, 3);
    let (out, log) = (dir.path().join("out"), dir.path().join("run.jsonl"));
    let o = hairblend()
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(out.join("shot.{frame:04}.exr"))
        .args(["--quiet", "--log"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert_eq!(files_in(&out), exr_names([1, 2]));
    let lines = log_lines(&log);
    let s = statuses(&lines);
    let want = [(1, "rendered"), (2, "rendered"), (3, "failed"), (4, "not_attempted"), (5, "not_attempted")];
    let want: Vec<(u64, String)> =
        want.iter().chain(&[(6, "not_attempted")]).map(|(f, st)| (*f, st.to_string())).collect();
    assert_eq!(s, want);
    assert!(lines[2]["error"].as_str().unwrap().contains("hair.0003.hsf"), "{}", lines[2]);
    for l in &lines[3..6] {
        assert_eq!(l["reason"], "an earlier frame failed");
        assert!(l.get("error").is_none() && l.get("fingerprint").is_none(), "never begun: {l}");
        assert!(l["output"].as_str().unwrap().ends_with(&format!("shot.{:04}.exr", l["frame"].as_u64().unwrap())));
    }
    let summary = lines.last().unwrap();
    assert_eq!(summary["not_attempted"], serde_json::json!([4, 5, 6]));
    assert_eq!(summary["failed"][0]["frame"], 3);
    assert_eq!(summary["interrupted"], false);
    let run = &lines[0]["run"];
    assert!(run.is_string() && lines.iter().all(|l| &l["run"] == run), "one run id on every line");
}

#[test]
fn ctrl_c_ends_even_a_keep_going_run_and_logs_the_frames_not_begun_as_not_attempted() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("shot.toml");
    // Bigger frames, so that the signal lands mid-sequence.
    std::fs::write(&scene, tiny_shot(160, 48).replace("resolution = 16", "resolution = 256")).unwrap();
    let (out, log) = (dir.path().join("out"), dir.path().join("run.jsonl"));
    let mut child = hairblend()
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(out.join("shot.{frame:04}.exr"))
        .args(["--keep-going", "--quiet", "--threads", "2", "--log"])
        .arg(&log)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Signalled once the first frame is written, however long that takes.
    let first = out.join("shot.0001.exr");
    wait_for(&mut child, "the first frame", || first.exists());
    signal(&child, rustix::process::Signal::INT);
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success(), "an interrupted run fails");
    let lines = log_lines(&log);
    let s = statuses(&lines);
    assert_eq!(s.iter().map(|(f, _)| *f).collect::<Vec<_>>(), (1..=48).collect::<Vec<_>>(), "every frame has a line");
    let rendered = s.iter().take_while(|(_, st)| st == "rendered").count();
    let failed = s[rendered..].iter().take_while(|(_, st)| st == "failed").count();
    assert!(rendered >= 1 && failed <= 1, "{s:?}");
    if failed == 1 {
        assert_eq!(lines[rendered]["error"], "interrupted", "only the frame in progress fails");
    }
    let rest = &s[rendered + failed..];
    assert!(!rest.is_empty() && rest.iter().all(|(_, st)| st == "not_attempted"), "{s:?}");
    assert!(lines[rendered + failed]["reason"].as_str().unwrap().contains("stop requested"));
    let summary = lines.last().unwrap();
    assert_eq!(summary["interrupted"], true);
    assert_eq!(summary["not_attempted"].as_array().unwrap().len(), rest.len());
    assert_eq!(summary["success"], false);
    assert!(files_in(&out).iter().all(|n| n.ends_with(".exr")), "no temporaries left: {:?}", files_in(&out));
    assert_eq!(files_in(&out).len(), rendered);
    eprintln!("interrupted after {rendered} rendered, {failed} cut short, {} not attempted", rest.len());
}
