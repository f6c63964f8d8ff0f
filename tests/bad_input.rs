//! Bad input, faults and determinism: each case damages a small synthetic
//! campaign and runs the `spaghetti` binary on it. Refused: exit 1 before
//! any work. Failed: that run fails with a message, the others go on (exit
//! 2). Warned: processed, with the warning in the run's `message`.

use std::path::{Path, PathBuf};
use std::process::Command;

use spaghetti::synth::{self, SynthConfig};

mod common;
use common::{copy_dir, edit, pipeline_toml, run_damaged, run_in, template, Outcome};

const SLOW: &str = "u090_r01";
const FAST: &str = "u360_r01";

fn daq(data: &Path) -> PathBuf {
    data.join("runs").join(FAST).join("daq.csv")
}

fn frame(data: &Path, run: &str, k: usize) -> PathBuf {
    data.join("runs")
        .join(run)
        .join("frames")
        .join(format!("frame_{k:06}.png"))
}

#[test]
fn the_undamaged_campaign_runs_clean() {
    let o = run_damaged(|_| {}, &[]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(o.row(FAST), ("ok".into(), String::new()));
}

// --- configuration ---

#[test]
fn pipeline_toml_typo_is_refused() {
    let o = run_damaged(|_| {}, &["[modes]", "max_mode = 4"]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.contains("max_mode") && o.stderr.contains("pipeline.toml"),
        "{}",
        o.stderr
    );
    assert!(
        !o.out.join("summary.csv").exists(),
        "refused before any work"
    );
}

#[test]
fn unknown_keys_in_setup_and_run_are_refused_with_the_nearest_known_one() {
    // setup.toml is the rig's: a misspelt key is refused before any work.
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                t.replace("exposure_s =", "exposur_s =")
            })
        },
        &[],
    );
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("setup.toml")
            && o.stderr.contains("unknown key `exposur_s` in [camera]")
            && o.stderr.contains("did you mean `exposure_s`?"),
        "{}",
        o.stderr
    );
    assert!(!o.out.exists(), "nothing written: {}", o.out.display());
    // run.toml is one run's: that run fails, naming the file and the key.
    let o = run_damaged(
        |d| {
            edit(&d.join("runs").join(FAST).join("run.toml"), |t| {
                format!("{t}operator = \"A. B.\"\n")
            })
        },
        &[],
    );
    assert_eq!(o.code, 2, "{}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "failed");
    assert!(
        message.contains("run.toml") && message.contains("unknown key `operator`"),
        "{message}"
    );
    assert_eq!(o.row(SLOW).0, "ok");
}

#[test]
fn bad_rig_constants_are_refused() {
    for (from, to, key) in [
        (
            "bending_rigidity_n_mm2 = 22.0",
            "bending_rigidity_n_mm2 = -22.0",
            "bending_rigidity_n_mm2",
        ),
        ("fps = 30.0", "fps = 0.0", "camera.fps"),
        ("mm_per_px = 0.73", "mm_per_px = 0.0", "mm_per_px"),
        (
            "bending_rigidity_n_mm2 = 22.0\n",
            "",
            "bending_rigidity_n_mm2",
        ),
        (
            "nozzle_px = [47.6, 7.3]",
            "nozzle_px = [147.6, 7.3]",
            "nozzle_px",
        ),
        ("roi = [0, 0, 96, 322]", "roi = [0, 0, 96, 400]", "roi"),
        ("roi = [0, 0, 96, 322]", "roi = [0, 0, 96, 0]", "is empty"),
        ("bits = 10", "bits = 40", "daq.bits"),
        (
            "density_kg_m3 = 1380.0",
            "density_kg_m3 = -5.0",
            "fluid.density_kg_m3",
        ),
        (
            "diameter_mm = 0.22",
            "diameter_mm = 50.0",
            "wire.diameter_mm",
        ),
    ] {
        let o = run_damaged(
            |d| edit(&d.join("setup.toml"), |t| t.replace(from, to)),
            &[],
        );
        assert_eq!(o.code, 1, "{to}: {}", o.stderr);
        assert!(
            o.stderr.contains("setup.toml") && o.stderr.contains(key),
            "{to}: {}",
            o.stderr
        );
    }
}

#[test]
fn bad_run_settings_fail_that_run() {
    for (to, needle) in [
        ("nominal_speed_mm_s = -360.0", "nominal_speed_mm_s"),
        ("", "nominal_speed_mm_s"),
    ] {
        let o = run_damaged(
            |d| {
                edit(&d.join("runs").join(FAST).join("run.toml"), |t| {
                    t.replace("nominal_speed_mm_s = 360.0", to)
                })
            },
            &[],
        );
        assert_eq!(o.code, 2, "{}", o.stderr);
        let (status, message) = o.row(FAST);
        assert_eq!(status, "failed");
        assert!(
            message.contains("run.toml") && message.contains(needle),
            "{message}"
        );
        assert!(!o.has_timeseries(FAST) && o.has_timeseries(SLOW));
    }
}

#[test]
fn an_out_folder_inside_the_data_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let output = Command::new(env!("CARGO_BIN_EXE_spaghetti"))
        .args(["run", "--config", &pipeline_toml(dir.path(), &[])])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(data.join("results"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("never written to"));
    assert!(!data.join("results").exists());
}

// --- DAQ ---

/// Damage the fast run's daq.csv and expect it to fail with `needle` in its message.
fn daq_fails(damage: impl FnOnce(String) -> String, needle: &str) {
    let o = run_damaged(|d| edit(&daq(d), damage), &[]);
    assert_eq!(o.code, 2, "{needle}: {}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "failed", "{needle}");
    assert!(
        message.contains("daq.csv") && message.contains(needle),
        "{needle}: {message}"
    );
    assert!(!o.has_timeseries(FAST));
    assert_eq!(o.row(SLOW).0, "ok");
}

fn replace_line(text: String, line: usize, with: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                with.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

#[test]
fn daq_empty_header_only_or_wrong_header() {
    daq_fails(|_| String::new(), "empty");
    daq_fails(|t| t.lines().next().unwrap().to_string() + "\n", "samples");
    daq_fails(
        |t| t.replacen("time_s,load_count,led_count", "t,load,led", 1),
        "line 1",
    );
}

#[test]
fn daq_columns_are_found_by_name_and_extra_ones_warned_about() {
    // A temperature channel first, then the columns in another order: the
    // same numbers as the original, so the same results, with one warning.
    let reference = run_damaged(|_| {}, &[]);
    let o = run_damaged(
        |d| {
            edit(&daq(d), |t| {
                t.lines()
                    .enumerate()
                    .map(|(i, line)| {
                        let f: Vec<&str> = line.split(',').collect();
                        let temp = if i == 0 { "temp_c" } else { "21.5" };
                        format!("{temp},{},{},{}\n", f[2], f[0], f[1])
                    })
                    .collect()
            })
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "ok");
    assert!(
        message.contains("extra column(s) `temp_c` ignored"),
        "{message}"
    );
    let series = |o: &Outcome| {
        std::fs::read_to_string(o.out.join("runs").join(FAST).join("timeseries.csv")).unwrap()
    };
    assert_eq!(series(&o), series(&reference));
    daq_fails(
        |t| t.replacen("time_s,load_count,led_count", "time_s,load_count,led", 1),
        "no `led_count` column",
    );
}

#[test]
fn daq_bad_numbers_name_their_line() {
    daq_fails(|t| replace_line(t, 100, "0.098000,abc,35"), "line 100");
    daq_fails(|t| replace_line(t, 200, "0.198000,NaN,35"), "line 200");
    daq_fails(|t| replace_line(t, 300, "0.100000,150,35"), "line 300");
    daq_fails(
        |t| replace_line(t, 301, "0.250000,150,35"),
        "does not increase",
    );
    daq_fails(|t| replace_line(t, 400, "0.398000,5000,35"), "outside");
}

#[test]
fn daq_truncated_last_line_is_dropped_with_a_warning() {
    let o = run_damaged(
        |d| edit(&daq(d), |t| t.trim_end().to_string() + "\n1.5,12"),
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "ok");
    assert!(message.contains("truncated"), "{message}");
}

#[test]
fn daq_gaps_short_and_long() {
    // Lines 500..=510 (10 ms, less than a 33 ms frame period): warned.
    let drop = |from: usize, to: usize| {
        move |t: String| {
            t.lines()
                .enumerate()
                .filter(|(i, _)| !(from..=to).contains(&(i + 1)))
                .map(|(_, l)| l)
                .collect::<Vec<_>>()
                .join("\n")
                + "\n"
        }
    };
    let o = run_damaged(|d| edit(&daq(d), drop(500, 510)), &[]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.row(FAST).1.contains("gap"), "{:?}", o.row(FAST));
    // 100 ms: failed.
    daq_fails(drop(500, 600), "gap");
}

#[test]
fn daq_led_never_on_or_twice() {
    let never = |t: String| {
        t.lines()
            .enumerate()
            .map(|(i, l)| {
                if i == 0 {
                    return l.to_string();
                }
                let f: Vec<&str> = l.split(',').collect();
                format!("{},{},35", f[0], f[1])
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    };
    daq_fails(never, "never switches on");
    let twice = |t: String| {
        let n = t.lines().count();
        t.lines()
            .enumerate()
            .map(|(i, l)| {
                let f: Vec<&str> = l.split(',').collect();
                if i > n - 100 && i < n - 50 {
                    format!("{},{},35", f[0], f[1])
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    };
    daq_fails(twice, "2 times");
}

// --- frames ---

fn frames_fail(damage: impl FnOnce(&Path), needle: &str) {
    let o = run_damaged(damage, &[]);
    assert_eq!(o.code, 2, "{needle}: {}", o.stderr);
    let (status, message) = o.row(FAST);
    assert_eq!(status, "failed", "{needle}");
    assert!(message.contains(needle), "{needle}: {message}");
}

#[test]
fn a_resized_frame_fails_its_run() {
    frames_fail(
        |d| {
            let img = image::GrayImage::from_pixel(100, 100, image::Luma([200]));
            img.save(frame(d, FAST, 7)).unwrap();
        },
        "frame 7",
    );
}

fn truncate(p: &Path) {
    let bytes = std::fs::read(p).unwrap();
    std::fs::write(p, &bytes[..bytes.len() / 2]).unwrap();
}

/// The slow run's first lit frame, near which the LED's switch-on is read.
fn slow_led_frame() -> usize {
    let truth: synth::truth::Truth =
        serde_json::from_str(&std::fs::read_to_string(template().join("truth.json")).unwrap())
            .unwrap();
    let run = truth.runs.iter().find(|r| r.run_id == SLOW).unwrap();
    (run.led_video_time_s * SynthConfig::default().camera.fps).round() as usize
}

#[test]
fn a_corrupt_frame_is_flagged_and_the_run_goes_on() {
    // One truncated PNG and one that is no PNG at all, among the slow run's
    // ~50 frames: flagged `corrupt_frame`, named in the message, the run ok.
    let lit = slow_led_frame();
    let (a, b) = (lit + 9, lit + 20);
    let o = run_damaged(
        |d| {
            truncate(&frame(d, SLOW, a));
            std::fs::write(frame(d, SLOW, b), b"not a png").unwrap();
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let (status, message) = o.row(SLOW);
    assert_eq!(status, "ok");
    assert!(
        message.contains(&format!("[{a}, {b}]")) && message.contains("corrupt_frame"),
        "{message}"
    );
    let mut r =
        csv::Reader::from_path(o.out.join("runs").join(SLOW).join("timeseries.csv")).unwrap();
    let flagged: Vec<String> = r
        .records()
        .map(|x| x.unwrap())
        .filter(|x| x[x.len() - 1].contains("corrupt_frame"))
        .map(|x| x[0].to_string())
        .collect();
    assert_eq!(flagged, [a.to_string(), b.to_string()]);
}

#[test]
fn too_many_corrupt_frames_or_one_at_the_led_fail_the_run() {
    let lit = slow_led_frame();
    let o = run_damaged(
        |d| {
            for k in 0..4 {
                truncate(&frame(d, SLOW, lit + 5 + 3 * k));
            }
        },
        &[],
    );
    let (status, message) = o.row(SLOW);
    assert_eq!((o.code, status.as_str()), (2, "failed"), "{message}");
    assert!(message.contains("more than 5 %"), "{message}");
    let o = run_damaged(|d| truncate(&frame(d, SLOW, lit)), &[]);
    let (status, message) = o.row(SLOW);
    assert_eq!((o.code, status.as_str()), (2, "failed"), "{message}");
    assert!(
        message.contains("switch-on") && message.contains(&format!("frame {lit}")),
        "{message}"
    );
}

#[test]
fn colour_and_16_bit_frames_are_read() {
    let o = run_damaged(
        |d| {
            let p = frame(d, FAST, 20);
            let g = image::open(&p).unwrap().into_luma8();
            image::DynamicImage::ImageLuma8(g)
                .to_rgb8()
                .save(&p)
                .unwrap();
            for k in 0..30 {
                let p = frame(d, SLOW, k);
                let g = image::open(&p).unwrap().into_luma8();
                image::DynamicImage::ImageLuma8(g)
                    .to_luma16()
                    .save(&p)
                    .unwrap();
            }
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.row(FAST).1.contains("colour"), "{:?}", o.row(FAST));
    assert_eq!(o.row(SLOW), ("ok".into(), String::new()));
}

#[test]
fn a_white_frame_is_flagged_and_the_run_goes_on() {
    let o = run_damaged(
        |d| {
            let p = frame(d, FAST, 20);
            let (w, h) = image::image_dimensions(&p).unwrap();
            image::GrayImage::from_pixel(w, h, image::Luma([255]))
                .save(&p)
                .unwrap();
            let p = frame(d, SLOW, 2);
            image::GrayImage::from_pixel(w, h, image::Luma([0]))
                .save(&p)
                .unwrap();
        },
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let mut r =
        csv::Reader::from_path(o.out.join("runs").join(FAST).join("timeseries.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    let row = rows
        .iter()
        .find(|x| &x[0] == "20")
        .expect("frame 20 keeps its row");
    assert!(row[row.len() - 1].contains("unusable_frame"), "{row:?}");
    assert!(row[4].is_empty(), "no energy for a white frame");
    // The force is still measured.
    assert!(!row[3].is_empty());
    // The black frame before the LED did not spoil the slow run's background.
    assert_eq!(o.row(SLOW).0, "ok");
}

#[test]
fn no_frame_with_the_led_on_fails_the_run() {
    frames_fail(
        |d| {
            let setup = std::fs::read_to_string(d.join("setup.toml")).unwrap();
            let v: toml::Value = setup.parse().unwrap();
            let roi: Vec<u32> = v["camera"]["led"]["roi"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_integer().unwrap() as u32)
                .collect();
            for k in 0.. {
                let p = frame(d, FAST, k);
                if !p.exists() {
                    break;
                }
                let mut img = image::open(&p).unwrap().into_luma8();
                for y in roi[1]..roi[1] + roi[3] {
                    for x in roi[0]..roi[0] + roi[2] {
                        img.put_pixel(x, y, image::Luma([60]));
                    }
                }
                img.save(&p).unwrap();
            }
        },
        "LED",
    );
}

/// The fastest run of data-samples alone (it buckles), damaged, and run.
fn fast_sample_run(damage: impl FnOnce(&Path)) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    let data = dir.path().join("data");
    std::fs::create_dir_all(data.join("runs")).unwrap();
    std::fs::copy(samples.join("setup.toml"), data.join("setup.toml")).unwrap();
    copy_dir(
        &samples.join("runs").join(FAST),
        &data.join("runs").join(FAST),
    );
    run_in(dir, damage, &[])
}

#[test]
fn a_wire_leaving_the_roi_is_flagged() {
    // A front view too narrow for the fast run's buckled wire.
    let o = fast_sample_run(|d| {
        edit(&d.join("setup.toml"), |t| {
            t.replace("roi = [0, 0, 96, 322]", "roi = [40, 0, 16, 322]")
        });
    });
    assert!(o.code == 0 || o.code == 2, "{}", o.stderr);
    let text =
        std::fs::read_to_string(o.out.join("runs").join(FAST).join("timeseries.csv")).unwrap();
    let flagged = text.lines().filter(|l| l.contains("leaves_roi")).count();
    assert!(flagged > 0, "{text}");
}

// --- physics ---

#[test]
fn without_zeta_every_run_keeps_its_dimensional_results_and_the_exit_says_so() {
    // No run named in friction.runs exists: zeta cannot be fitted.
    let o = run_damaged(|_| {}, &["[friction]", "runs = [\"nope\"]"]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(o.stdout.contains("zeta: not fitted"), "{}", o.stdout);
    let mut r = csv::Reader::from_path(o.out.join("summary.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for row in r.records().map(|x| x.unwrap()) {
        assert_eq!(&row[col("status")], "ok", "{row:?}");
        assert!(
            row[col("message")].contains("friction.zeta_pa_s"),
            "{row:?}"
        );
        assert!(row[col("bending_length_mm")].is_empty(), "{row:?}");
        assert!(row[col("peak_force_star")].is_empty(), "{row:?}");
        // The dimensional columns are there.
        assert!(
            row[col("speed_mm_s")].parse::<f64>().unwrap() > 50.0,
            "{row:?}"
        );
        assert!(
            row[col("peak_force_n")].parse::<f64>().unwrap() > 0.0,
            "{row:?}"
        );
        let ts = std::fs::read_to_string(o.out.join("runs").join(&row[0]).join("timeseries.csv"))
            .unwrap();
        let line = ts.lines().nth(6).unwrap();
        let fields: Vec<&str> = line.split(',').collect();
        // length_mm and force_n filled, time_star and force_star empty.
        assert!(!fields[2].is_empty() && !fields[3].is_empty(), "{line}");
        assert!(fields[6].is_empty() && fields[8].is_empty(), "{line}");
    }
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(o.out.join("friction.json")).unwrap())
            .unwrap();
    assert!(f["zeta_pa_s"].is_null(), "{f}");
    assert!(
        f["how_to_go_on"].as_str().unwrap().contains("zeta_pa_s"),
        "{f}"
    );
    let html = std::fs::read_to_string(o.out.join("report.html")).unwrap();
    assert!(html.contains("zeta could not be fitted"), "{html}");
    assert!(o
        .out
        .join("runs")
        .join(FAST)
        .join("force_energy.png")
        .is_file());
    // Given, it goes through.
    let o = run_damaged(
        |_| {},
        &["[friction]", "runs = [\"nope\"]", "zeta_pa_s = 6.12"],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
}

#[test]
fn a_slow_run_that_buckles_is_fitted_below_five_bending_lengths_and_before_its_peak() {
    // Only the fastest run: it is the slowest, and it buckles. Between 1
    // and 5 bending lengths (21.6 to 108 mm) at 360 mm/s and 30 fps it has
    // 7 frames: the fit is made, and called doubtful (exit 2).
    let o = fast_sample_run(|_| {});
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stdout.contains("DOUBTFUL: only") && o.stdout.contains("frames in the friction window"),
        "{}",
        o.stdout
    );
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(o.out.join("friction.json")).unwrap())
            .unwrap();
    let mut r = csv::Reader::from_path(o.out.join("summary.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let row = r.records().next().unwrap().unwrap();
    let get = |name: &str| -> f64 {
        row[header.iter().position(|h| h == name).unwrap()]
            .parse()
            .unwrap()
    };
    let (l, peak_s) = (get("bending_length_mm"), get("peak_time_s"));
    let [lo, hi] = [0, 1].map(|i| f["windows_mm"][0][i].as_f64().unwrap());
    assert!(
        (lo - l).abs() < 1e-6 * l && (hi - 5.0 * l).abs() < 1e-6 * l,
        "{lo} {hi} {l}"
    );
    assert!(f["windows_s"][0][1].as_f64().unwrap() < peak_s, "{f}");
    // data-samples' truth: 6.12 Pa s.
    let zeta = f["zeta_pa_s"].as_f64().unwrap();
    assert!((zeta / 6.12 - 1.0).abs() < 0.02, "{zeta}");
}

#[test]
fn a_run_too_short_for_one_mode_fails() {
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0];
    cfg.campaign.repeats = 1;
    cfg.rig.extrusion_length_mm = 4.0;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("short");
    synth::write_campaign(&cfg, 2, "test", &data, &spaghetti::pipeline::Silent).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_spaghetti"))
        .args([
            "run",
            "--config",
            &pipeline_toml(dir.path(), &["[friction]", "zeta_pa_s = 6.12"]),
        ])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1), "no run processed");
    let summary = std::fs::read_to_string(dir.path().join("out").join("summary.csv")).unwrap();
    assert!(
        summary.contains("failed") && summary.contains("enough rows"),
        "{summary}"
    );
}

// --- faults ---

#[test]
fn a_killed_run_leaves_only_whole_files_and_a_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let config = pipeline_toml(dir.path(), &[]);
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_spaghetti"))
            .args(["run", "--config", &config])
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    for delay_ms in [300, 1200, 1700] {
        let mut child = spawn();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        child.wait().unwrap();
        check_whole(&out);
    }
    let status = spawn().wait().unwrap();
    assert_eq!(status.code(), Some(0));
    check_whole(&out);
    assert!(out.join("friction.json").is_file());
}

/// Every CSV and JSON under `dir` parses; no temporary file is complete-looking.
fn check_whole(dir: &Path) {
    if !dir.exists() {
        return;
    }
    for e in walk(dir) {
        let name = e.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".csv") {
            let mut r = csv::Reader::from_path(&e).unwrap();
            let n = r.headers().unwrap().len();
            for rec in r.records() {
                assert_eq!(rec.unwrap().len(), n, "{}", e.display());
            }
        } else if name.ends_with(".json") {
            let _: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&e).unwrap()).unwrap();
        }
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn same_output_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let config = pipeline_toml(dir.path(), &[]);
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    let run = |threads: &str, out: &Path| {
        let status = Command::new(env!("CARGO_BIN_EXE_spaghetti"))
            .env("RAYON_NUM_THREADS", threads)
            .args(["run", "--config", &config])
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out)
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap();
        assert_eq!(status.code(), Some(0));
    };
    let (a, b) = (dir.path().join("one"), dir.path().join("two"));
    run("1", &a);
    run("2", &b);
    let files_a = walk(&a);
    let files_b = walk(&b);
    assert_eq!(files_a.len(), files_b.len());
    for (fa, fb) in files_a.iter().zip(&files_b) {
        assert_eq!(fa.strip_prefix(&a).unwrap(), fb.strip_prefix(&b).unwrap());
        let (mut x, mut y) = (std::fs::read(fa).unwrap(), std::fs::read(fb).unwrap());
        if fa.ends_with("provenance.json") {
            // Timings aside.
            let strip = |bytes: &[u8]| {
                let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
                // Timings, and the out folder's name, aside.
                v.as_object_mut().unwrap().remove("stage_times_s");
                v.as_object_mut().unwrap().remove("total_s");
                v["config"].as_object_mut().unwrap().remove("out");
                serde_json::to_vec(&v).unwrap()
            };
            (x, y) = (strip(&x), strip(&y));
        }
        if fa.ends_with("report.html") {
            // The stamp line (date, out folder) aside.
            let strip = |bytes: &[u8]| -> Vec<u8> {
                String::from_utf8_lossy(bytes)
                    .lines()
                    .filter(|l| !l.contains("class=\"stamp\""))
                    .collect::<Vec<_>>()
                    .join("\n")
                    .into_bytes()
            };
            (x, y) = (strip(&x), strip(&y));
        }
        assert!(x == y, "{} differs between 1 and 2 threads", fa.display());
    }
}

// --- regressions found by fuzzing (fuzz/) ---

#[test]
fn fuzz_regressions_are_errors_not_panics() {
    // An LED trace that is low at the start but never rises through half
    // way after being clearly low: found by the daq_csv target.
    let bytes = include_bytes!("fuzz_regressions/daq_edge_without_a_rise.csv");
    let path = Path::new("daq.csv");
    if let Ok((log, _)) = spaghetti::recording::parse_daq(&bytes[..], path, 10, 1000.0, 0.033) {
        let _ = spaghetti::recording::sync::daq_edge(&log.time_s, &log.led_count);
    }
}

#[test]
fn a_run_that_fails_on_a_rerun_loses_its_old_timeseries() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let out = dir.path().join("out");
    let config = pipeline_toml(dir.path(), &[]);
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_spaghetti"))
            .args(["run", "--config", &config])
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
            .status
            .code()
    };
    assert_eq!(run(), Some(0));
    let series = out.join("runs").join(FAST).join("timeseries.csv");
    assert!(series.is_file());
    std::fs::write(daq(&data), "").unwrap();
    assert_eq!(run(), Some(2));
    assert!(
        !series.exists(),
        "a failed run keeps no time series from an earlier run"
    );
}

// --- plausibility ---

#[test]
fn a_scale_typo_in_one_view_fails_every_run_naming_mm_per_px() {
    // The front view's 0.73 mm/px typed 7.3 (data-samples' rig has 0.7x):
    // its tip moves ten times faster along x than the mirror's.
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                let at = t.find("mm_per_px = ").unwrap() + "mm_per_px = ".len();
                let end = at + t[at..].find('\n').unwrap();
                let value: f64 = t[at..end].trim().parse().unwrap();
                format!("{}{}{}", &t[..at], value * 10.0, &t[end..])
            })
        },
        &[],
    );
    assert_eq!(o.code, 1, "{}", o.stderr);
    for id in [SLOW, FAST] {
        let (status, message) = o.row(id);
        assert_eq!(status, "failed");
        assert!(message.contains("mm_per_px"), "{message}");
    }
}

#[test]
fn a_daq_log_that_ends_before_the_stop_reports_no_peak_and_says_why() {
    // Cut the fast run's log at 60 % of its length: before the motor stops.
    let o = run_damaged(
        |d| {
            edit(&daq(d), |t| {
                let lines: Vec<&str> = t.lines().collect();
                let keep = lines.len() * 6 / 10;
                lines[..keep].join("\n") + "\n"
            })
        },
        &[],
    );
    assert!(o.code == 0 || o.code == 2, "{}", o.stderr);
    let mut r = csv::Reader::from_path(o.out.join("summary.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let row = r
        .records()
        .map(|x| x.unwrap())
        .find(|x| &x[0] == FAST)
        .unwrap();
    let get = |name: &str| row[header.iter().position(|h| h == name).unwrap()].to_string();
    assert_eq!(get("status"), "ok");
    assert!(get("message").contains("the DAQ log ends"), "{row:?}");
    assert!(
        get("peak_force_n").is_empty() && get("critical_length_star").is_empty(),
        "{row:?}"
    );
}

#[test]
fn an_exposure_written_rounded_is_a_full_period_with_a_warning() {
    // 30 fps: 1/30 = 0.0333333...; 0.033334 is 0.002 % longer.
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                let at = t.find("exposure_s = ").unwrap();
                let end = at + t[at..].find('\n').unwrap();
                format!("{}exposure_s = 0.033334{}", &t[..at], &t[end..])
            })
        },
        &[],
    );
    assert!(o.code == 0 || o.code == 2, "{}", o.stderr);
    assert!(
        o.row(SLOW).1.contains("taken as a full period"),
        "{:?}",
        o.row(SLOW)
    );
    // 1 % longer is refused, naming the key.
    let o = run_damaged(
        |d| {
            edit(&d.join("setup.toml"), |t| {
                let at = t.find("exposure_s = ").unwrap();
                let end = at + t[at..].find('\n').unwrap();
                format!("{}exposure_s = 0.0337{}", &t[..at], &t[end..])
            })
        },
        &[],
    );
    assert_eq!(o.code, 1);
    assert!(o.stderr.contains("exposure_s"), "{}", o.stderr);
}
