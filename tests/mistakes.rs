//! A new user's mistakes, one at a time, and what the binary says about
//! each in its own words: the exit status, the line that names the
//! mistake, and that nothing is silent.

use std::path::Path;
use std::process::Command;

mod common;
use common::{copy_dir, edit, run_damaged, template};

const SLOW: &str = "u090_r01";
const FAST: &str = "u360_r01";

fn spaghetti() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spaghetti"))
}

/// A frame of the slow run two thirds through it: the wire hangs in the
/// views, well away from the LED's switch-on and the motor's stop.
fn middle_frame(data: &Path) -> std::path::PathBuf {
    let frames = data.join("runs").join(SLOW).join("frames");
    let count = std::fs::read_dir(&frames).unwrap().count();
    frames.join(format!("frame_{:06}.png", 2 * count / 3))
}

#[test]
fn a_misspelt_key_in_setup_toml_is_refused_with_the_nearest_known_one() {
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                t.replace("diameter_mm =", "diamter_mm =")
            })
        },
        &[],
    );
    assert_eq!(o.code, 1, "{}", o.stderr);
    let line = o
        .stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("{}", o.stderr));
    // One clean line: the file, the line and column, the key as written,
    // the one meant; not the parser's `missing field` at `[wire]`.
    assert!(line.contains("setup.toml: line "), "{line}");
    assert!(
        line.contains("key `wire.diamter_mm`") && line.contains("did you mean `diameter_mm`?"),
        "{line}"
    );
    assert!(
        !line.contains('|') && !line.contains("missing field"),
        "{line}"
    );
    let text = std::fs::read_to_string(template().join("setup.toml")).unwrap();
    let number = 1 + text
        .lines()
        .position(|l| l.starts_with("diameter_mm"))
        .unwrap();
    assert!(line.contains(&format!("line {number}, column 1")), "{line}");
}

#[test]
fn a_number_in_quotes_is_said_in_words() {
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                t.lines()
                    .map(|l| {
                        if l.starts_with("fps =") {
                            "fps = \"30\""
                        } else {
                            l
                        }
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            })
        },
        &[],
    );
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("key `camera.fps`")
            && o.stderr
                .contains("a number is needed, written without quotes (fps = 30)"),
        "{}",
        o.stderr
    );
    assert!(!o.stderr.contains("f64"), "{}", o.stderr);
}

#[test]
fn a_run_s_warnings_reach_the_terminal() {
    // A truncated frame: flagged, and said on the closing lines (stdout),
    // with the run's id; the status stays 0.
    let o = run_damaged(
        |d| {
            let p = middle_frame(d);
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let line = o
        .stdout
        .lines()
        .find(|l| {
            l.contains(&format!("warning {SLOW}:")) || l.contains(&format!("warnings {SLOW}:"))
        })
        .unwrap_or_else(|| panic!("no warning line for {SLOW}: {}", o.stdout));
    assert!(line.contains("corrupt_frame"), "{line}");
    assert!(
        !o.stdout.contains(&format!(" {FAST}:")),
        "the undamaged run has no warning line: {}",
        o.stdout
    );
}

#[test]
fn a_frame_missing_from_the_middle_is_flagged_as_an_undecodable_one() {
    let mut missing = String::new();
    let o = run_damaged(
        |d| {
            let p = middle_frame(d);
            missing = p.file_name().unwrap().to_string_lossy().into_owned();
            std::fs::remove_file(p).unwrap();
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let (status, message) = o.row(SLOW);
    assert_eq!(status, "ok");
    assert!(
        message.contains("corrupt_frame")
            && message.contains(&missing)
            && message.contains("missing"),
        "{message}"
    );
    let k: usize = missing[6..12].parse().unwrap();
    let mut r =
        csv::Reader::from_path(o.out.join("runs").join(SLOW).join("timeseries.csv")).unwrap();
    let flagged: Vec<usize> = r
        .records()
        .map(|x| x.unwrap())
        .filter(|x| x[x.len() - 1].contains("corrupt_frame"))
        .map(|x| x[0].parse().unwrap())
        .collect();
    assert_eq!(flagged, [k]);
}

#[test]
fn a_missing_run_toml_says_it_is_required_and_what_it_holds() {
    let o = run_damaged(
        |d| std::fs::remove_file(d.join("runs").join(FAST).join("run.toml")).unwrap(),
        &[],
    );
    assert_eq!(o.code, 2, "{}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "failed");
    assert!(
        message.contains("run.toml: missing")
            && message.contains("nominal_speed_mm_s")
            && message.contains("repeat"),
        "{message}"
    );
    assert!(
        o.stdout.contains(&format!("FAILED {FAST}: ")),
        "{}",
        o.stdout
    );
}

#[test]
fn a_data_folder_that_is_not_there_is_named_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |data: &Path| {
        spaghetti()
            .args(["run", "--config"])
            .arg(common::pipeline_toml(dir.path(), &[]))
            .arg("--data")
            .arg(data)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let missing = dir.path().join("no-such-campaign");
    let o = run(&missing);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}: no such folder", missing.display())),
        "{stderr}"
    );
    assert!(!out.exists(), "no out folder for nothing");
    // A folder without setup.toml, then without runs/.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let stderr = String::from_utf8_lossy(&run(&empty).stderr).into_owned();
    assert!(stderr.contains("setup.toml: missing"), "{stderr}");
    std::fs::copy(template().join("setup.toml"), empty.join("setup.toml")).unwrap();
    let stderr = String::from_utf8_lossy(&run(&empty).stderr).into_owned();
    assert!(stderr.contains("runs: missing"), "{stderr}");
    assert!(!out.exists(), "no out folder for nothing");
}

#[test]
fn without_pipeline_toml_the_defaults_are_said_and_results_go_to_stdout() {
    // In a folder without pipeline.toml: said on stderr, which defaults.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let o = spaghetti()
        .current_dir(dir.path())
        .args(["run", "--data", "data", "--out", "out"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(
        stderr.contains("no pipeline.toml") && stderr.contains("built-in default"),
        "{stderr}"
    );
    // `spaghetti run > log.txt` keeps the results; the progress stays on
    // the terminal.
    assert!(stdout.starts_with("2 of 2 runs processed"), "{stdout}");
    assert!(
        stdout.contains("zeta = ") && stdout.contains("report: "),
        "{stdout}"
    );
    assert!(!stderr.contains("runs processed"), "{stderr}");
    assert!(stderr.contains("measuring"), "{stderr}");
    assert!(!stdout.contains("measuring"), "{stdout}");
}

#[test]
fn predict_refuses_what_is_not_positive_and_carries_the_range() {
    let o = spaghetti()
        .args([
            "predict",
            "--zeta-u-n-per-um=-1",
            "--critical-length-um",
            "40",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--zeta-u-n-per-um") && stderr.contains("must be a positive number"),
        "{stderr}"
    );
    assert!(o.stdout.is_empty());
    let help = String::from_utf8_lossy(
        &spaghetti()
            .args(["predict", "--help"])
            .output()
            .unwrap()
            .stdout,
    )
    .into_owned();
    assert!(help.contains("Give exactly one of"), "{help}");
    // B = (L / c)^3 zeta U for c = 7, 8 and 6: 40^3/343, /512, /216 x 17.5e-12.
    let o = spaghetti()
        .args([
            "predict",
            "--critical-length-um",
            "40",
            "--zeta-u-n-per-um",
            "17.5e-12",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("3.2653e-9") && stdout.contains("2.1875e-9 to 5.1852e-9 for c = 6 to 8"),
        "{stdout}"
    );
}

#[test]
fn help_texts_name_what_they_mean() {
    let help = |args: &[&str]| {
        let o = spaghetti().args(args).arg("--help").output().unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let synth = help(&["synth"]);
    assert!(
        !synth.contains("synth::") && !synth.contains("src/"),
        "{synth}"
    );
    let simulate = help(&["simulate"]);
    assert!(
        simulate.contains("[default: hermite-simpson]"),
        "{simulate}"
    );
    assert!(!simulate.contains("the library's"), "{simulate}");
    let bench = help(&["bench"]);
    for target in ["sim", "vision", "pipeline", "robustness", "run"] {
        let line = bench
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("- {target}:")))
            .unwrap_or_else(|| panic!("{target}: {bench}"));
        assert!(line.contains("(about "), "{target}: {line}");
    }
    let run = help(&["run"]);
    for status in ["0 ", "1 ", "2 "] {
        assert!(run.contains(&format!("\n  {status}")), "{run}");
    }
    assert!(run.contains("warnings") || run.contains("warning"), "{run}");
}
