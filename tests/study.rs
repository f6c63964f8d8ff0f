//! `spaghetti study` on campaigns whose truth is known: four random rigs
//! (other wires, syrups, cameras and DAQs) each of one kappa0, put side by
//! side; and the folders a study must refuse.

use std::path::{Path, PathBuf};
use std::process::Command;

use spaghetti::config::PipelineConfig;
use spaghetti::model::ModelSettings;
use spaghetti::progress::Silent;
use spaghetti::study::{self, model_curve};
use spaghetti::synth::{self, truth::Truth};

mod common;
use common::{copy_dir, csv_rows, edit, template};

/// Random rig `seed` with every run at `kappa0` (1/l), three repeats at
/// four speeds (the slowest extrudes about 6 l, the others 8.7, 9.5 and
/// 10.3 l, so that two to three speeds buckle whatever kappa0), run
/// through the pipeline into `root/out<seed>`.
fn campaign(seed: u64, kappa0: f64, root: &Path) -> (PathBuf, Truth) {
    let mut cfg = synth::rig::random_rig(seed);
    cfg.campaign.kappa0_range = [kappa0, kappa0];
    cfg.campaign.repeats = 3;
    let u = cfg.campaign.speeds_mm_s[0];
    cfg.campaign.speeds_mm_s = vec![u, 3.0 * u, 4.0 * u, 5.0 * u];
    let data = root.join(format!("rig{seed}"));
    let truth = synth::write_campaign(&cfg, seed, "test", &data, &Silent).unwrap();
    let out = root.join(format!("out{seed}"));
    let pc = PipelineConfig {
        data,
        out: out.clone(),
        ..PipelineConfig::default()
    };
    spaghetti::pipeline::run_into(&pc, &Silent, &mut spaghetti::outputs::Output::new()).unwrap();
    (out, truth)
}

/// Four campaigns of kappa0 1e-3 to 0.2 /l: each one's zeta and B read
/// back as its truth, its critical lengths where the model puts the true
/// kappa0 (within 2.5 sigmas of their uncertainty, the distance printed), the
/// fitted kappa0 in the truth's order, the dimensionless collapse across
/// rigs better than the dimensional one, and the files as the issue
/// lays them out.
#[test]
fn four_rigs_of_different_kappa0_sit_on_the_model_s_curve() {
    let dir = tempfile::tempdir().unwrap();
    let kappas = [(11u64, 1e-3), (12, 1e-2), (13, 5e-2), (14, 0.2)];
    let made: Vec<(PathBuf, Truth)> = kappas
        .iter()
        .map(|&(seed, k)| campaign(seed, k, dir.path()))
        .collect();
    let outs: Vec<PathBuf> = made.iter().map(|m| m.0.clone()).collect();
    let study_dir = dir.path().join("study");
    let s = study::study(&outs, &study_dir, &Silent).unwrap();
    assert!(
        s.skipped.is_empty() && s.warnings.is_empty(),
        "{:?} {:?}",
        s.skipped,
        s.warnings
    );
    assert_eq!(s.campaigns.len(), 4);
    let settings = ModelSettings::from_config(&spaghetti::config::SimulationConfig::default());
    let mut fitted = Vec::new();
    for (i, ((c, (_, truth)), &(seed, k))) in s.campaigns.iter().zip(&made).zip(&kappas).enumerate()
    {
        // zeta and B as the campaign's truth: SI zeta, N mm^2 for B.
        assert!(
            (c.zeta_pa_s / truth.zeta_pa_s - 1.0).abs() < 0.01,
            "rig {seed}: zeta {} against {}",
            c.zeta_pa_s,
            truth.zeta_pa_s
        );
        let b = truth.bending_rigidity_n_mm2;
        assert!(
            (c.bending_rigidity_n_mm2 / b - 1.0).abs() < 0.01,
            "rig {seed}: B {} against {b}",
            c.bending_rigidity_n_mm2
        );
        assert!(
            c.critical_lengths_star.len() >= 4,
            "rig {seed}: {} runs buckled",
            c.critical_lengths_star.len()
        );
        let (mean, _) = c.critical_length_star();
        let (mean, u) = (mean.unwrap(), c.critical_length_star_uncertainty().unwrap());
        let model = model_curve::critical_length_star(k, &settings).unwrap();
        let off = (mean - model) / u;
        let truths: Vec<f64> = truth
            .runs
            .iter()
            .filter_map(|r| r.critical_length_star)
            .collect();
        let true_mean = truths.iter().sum::<f64>() / truths.len() as f64;
        eprintln!(
            "rig {seed}, kappa0 {k}: L_cr {mean:.4} +/- {u:.4} l (s.e. {:.4}), truth {true_mean:.4} l ({} runs), the model at the true kappa0 {model:.4} l: {off:+.2} sigmas; fitted kappa0 {:?} {:?}",
            c.critical_length_star_se().unwrap(), truths.len(), c.fitted_kappa0, s.kappa0_intervals[i]
        );
        // Four rigs checked at once: 2.5 sigmas is a 95 % chance for all
        // four together (Bonferroni), where 2 would fail a calibrated
        // uncertainty one time in five. Each rig sits below the model: its
        // truth does (the model's mesh against the synthetic truth's), and
        // the measured peak a little more (docs/benchmarks.md, session 21).
        assert!(
            off.abs() < 2.5,
            "rig {seed}: the model's curve at the true kappa0 is {off:+.2} sigmas from the point \
             ({mean:.3} +/- {u:.3} l against {model:.3} l)"
        );
        fitted.push(c.fitted_kappa0.unwrap());
    }
    assert!(
        fitted.windows(2).all(|w| w[1] > w[0]),
        "fitted kappa0 out of the truth's order: {fitted:?}"
    );
    let c = s.collapse;
    eprintln!("collapse: {c:?}");
    assert!(
        c.force_dimensionless.unwrap() < 0.5 * c.force_dimensional.unwrap(),
        "{c:?}"
    );
    assert!(
        c.energy_dimensionless.unwrap() < 0.5 * c.energy_dimensional.unwrap(),
        "{c:?}"
    );

    study::write::write(&s, &study_dir).unwrap();
    let (header, rows) = csv_rows(&study_dir.join("study.csv"));
    assert_eq!(header, study::write::STUDY_HEADER);
    assert_eq!(rows.len(), 4);
    let (header, rows) = csv_rows(&study_dir.join("critical_length_model.csv"));
    assert_eq!(header, ["kappa0", "critical_length_star"]);
    assert!(rows.len() >= 25);
    let lc: Vec<f64> = rows.iter().map(|r| r[1].parse().unwrap()).collect();
    assert!(lc.windows(2).all(|w| w[1] < w[0]), "{lc:?}");
    // Every campaign's curves on the one grid.
    let (header, rows) = csv_rows(&study_dir.join("master_curves.csv"));
    assert_eq!(header, ["campaign", "curve", "x", "mean", "std", "runs"]);
    let grid: Vec<String> = s.grid.iter().map(|&x| spaghetti::outputs::num(x)).collect();
    for r in &rows {
        assert!(grid.contains(&r[2]), "x {} off the grid", r[2]);
    }
    for c in &s.campaigns {
        assert!(
            rows.iter()
                .filter(|r| r[0] == c.name && r[1] == "force_star_vs_time_star")
                .count()
                > 50
        );
    }
    for stem in study::figures::STEMS {
        for ext in ["png", "svg"] {
            assert!(study_dir
                .join("figures")
                .join(format!("{stem}.{ext}"))
                .is_file());
        }
    }
    let html = std::fs::read_to_string(study_dir.join("report.html")).unwrap();
    assert!(html.contains("study_critical_length.png") && html.contains(&s.campaigns[3].name));
}

fn spaghetti(args: &[&Path]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_spaghetti"))
        .arg("study")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// One good out folder, beside an empty folder, one whose zeta is null,
/// one another version wrote, and itself again: the study is written from
/// the good one (exit 2), each bad one named with why, the repeat warned
/// of; with none good, nothing is written (exit 1); an --out inside an
/// input is refused.
#[test]
fn folders_that_are_not_finished_out_folders_are_named_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good");
    let pc = PipelineConfig {
        data: template().to_path_buf(),
        out: good.clone(),
        ..PipelineConfig::default()
    };
    spaghetti::pipeline::run_into(&pc, &Silent, &mut spaghetti::outputs::Output::new()).unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let no_zeta = dir.path().join("no-zeta");
    copy_dir(&good, &no_zeta);
    edit(&no_zeta.join("friction.json"), |t| {
        let mut v: serde_json::Value = serde_json::from_str(&t).unwrap();
        v["zeta_pa_s"] = serde_json::Value::Null;
        v.to_string()
    });
    let old = dir.path().join("old");
    copy_dir(&good, &old);
    edit(&old.join("provenance.json"), |t| {
        let mut v: serde_json::Value = serde_json::from_str(&t).unwrap();
        v["crate_version"] = "0.0.1".into();
        v.to_string()
    });
    let again = dir.path().join("again");
    copy_dir(&good, &again);
    let out = dir.path().join("study");
    let (code, stdout, stderr) = spaghetti(&[
        &good,
        &empty,
        &no_zeta,
        &old,
        &again,
        Path::new("--out"),
        &out,
    ]);
    assert_eq!(code, 2, "{stdout}{stderr}");
    assert!(
        stdout.contains("study of 2 campaigns (3 folders skipped)"),
        "{stdout}"
    );
    assert!(stdout.contains("empty: not a finished out folder: friction.json, summary.csv, master_curves.csv, provenance.json missing"), "{stdout}");
    assert!(
        stdout.contains("friction.json: zeta_pa_s is null"),
        "{stdout}"
    );
    assert!(stdout.contains("written by spaghetti 0.0.1"), "{stdout}");
    assert!(
        stdout.contains("good and again are the same dataset"),
        "{stdout}"
    );
    assert!(out.join("study.csv").is_file() && out.join("report.html").is_file());

    let none = dir.path().join("none");
    let (code, stdout, stderr) = spaghetti(&[&empty, &no_zeta, Path::new("--out"), &none]);
    assert_eq!(code, 1, "{stdout}{stderr}");
    assert!(
        stderr.contains("no usable out folder") && stderr.contains("zeta_pa_s is null"),
        "{stderr}"
    );
    assert!(!none.exists(), "a study of nothing wrote its folder");

    let inside = good.join("study");
    let (code, _, stderr) = spaghetti(&[&good, Path::new("--out"), &inside]);
    assert_eq!(code, 1);
    assert!(stderr.contains("inside the out folder"), "{stderr}");
    assert!(!inside.exists());
}
