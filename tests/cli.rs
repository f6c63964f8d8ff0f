//! The `spaghetti` binary, driven as a user would.

use std::process::Command;

fn spaghetti() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spaghetti"))
}

#[test]
fn simulate_writes_the_documented_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim.csv");
    let shapes = dir.path().join("shapes.csv");
    let status = spaghetti()
        .args(["simulate", "--t-end", "3", "--dt", "0.5", "--out"])
        .arg(&out)
        .arg("--shapes")
        .arg(&shapes)
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time_star,force_star,energy_star,base_curvature_star,tip_x_star,tip_y_star"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // One row per step from t = 1: 1, 1.5, ..., 3.
    assert_eq!(rows.len(), 5);
    assert_eq!(rows[0][0], 1.0);
    assert_eq!(rows[4][0], 3.0);
    // Short and nearly straight: the force is close to zeta U L = t.
    assert!((rows[4][1] - 3.0).abs() < 0.01, "{:?}", rows[4]);
    let shapes = std::fs::read_to_string(&shapes).unwrap();
    assert!(shapes.starts_with("time_star,s_star,x_star,y_star,kappa_star\n"));
    // No temporary file left beside the outputs.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 2);
}

#[test]
fn failing_simulation_exits_non_zero_and_says_when() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim.csv");
    let output = spaghetti()
        .args(["simulate", "--kappa0", "1e6", "--t-end", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("t* = 1.0"), "{stderr}");
    assert!(!out.exists(), "no output for a failed simulation");
}

#[test]
fn bad_setting_is_refused_with_its_name() {
    let output = spaghetti()
        .args(["simulate", "--dt=0", "--out", "/nonexistent/x.csv"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("dt"), "{stderr}");
}

#[test]
fn predict_gives_the_papers_trichocyst_rigidity_and_back() {
    // L = 40 um, zeta U = 17.5e-12 N/um, L/l = 7: B = (40/7)^3 * 17.5e-12 = 3.265e-9 N um^2.
    let output = spaghetti()
        .args([
            "predict",
            "--critical-length-um",
            "40",
            "--zeta-u-n-per-um",
            "17.5e-12",
        ])
        .output()
        .unwrap();
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("3.2653e-9"), "{stdout}");
    let output = spaghetti()
        .args([
            "predict",
            "--rigidity-n-um2",
            "3.2653e-9",
            "--zeta-u-n-per-um",
            "17.5e-12",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("40.00"), "{stdout}");
    // Both or neither: refused.
    let output = spaghetti()
        .args(["predict", "--zeta-u-n-per-um", "1e-12"])
        .output()
        .unwrap();
    assert!(!output.status.success());
}
