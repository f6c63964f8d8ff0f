//! The `spaghetti` command line: a thin layer over the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use spaghetti::config::PipelineConfig;
use spaghetti::pipeline::{Counts, Progress};
use spaghetti::simulate::elastica::{KAPPA, X, Y};
use spaghetti::simulate::{self, Scheme, SimParams};

#[derive(Parser)]
#[command(
    name = "spaghetti",
    version,
    about = "The inverse spaghetti problem: simulator and pipeline"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SpaceArg {
    /// The trapezoidal rule (second order).
    Trapezoid,
    /// Hermite-Simpson (fourth order).
    HermiteSimpson,
}

#[derive(Clone, Copy, ValueEnum)]
enum SchemeArg {
    Euler,
    Bdf2,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchTarget {
    /// The simulator: scheme, dt and resolution against the converged reference.
    Sim,
    /// Frames per second: decoding alone against decoding and the vision stage, 1 and 2 threads.
    Vision,
    /// The pipeline's settings against the campaign's truth.
    Pipeline,
    /// The pipeline on random rigs, each against its truth.
    Robustness,
    /// The whole `run` against decoding its frames alone, 1 and 2 threads.
    Run,
    /// All of them.
    All,
}

#[derive(Subcommand)]
enum Command {
    /// Process a campaign: friction, scaling, master curves, model, report.
    Run {
        /// Pipeline settings (TOML).
        #[arg(long, default_value = "pipeline.toml")]
        config: PathBuf,
        /// The campaign (overrides the config's `data`).
        #[arg(long)]
        data: Option<PathBuf>,
        /// The output folder (overrides the config's `out`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The paper's trichocyst estimate: bending rigidity from a critical
    /// length, or the critical length from a rigidity.
    Predict {
        /// Critical length (um).
        #[arg(long)]
        critical_length_um: Option<f64>,
        /// Bending rigidity (N um^2), for the inverse.
        #[arg(long)]
        rigidity_n_um2: Option<f64>,
        /// zeta U (N/um).
        #[arg(long)]
        zeta_u_n_per_um: f64,
        /// L_cr / l: the paper's measured 7.
        #[arg(long, default_value_t = 7.0)]
        critical_ratio: f64,
    },
    /// Write a synthetic campaign, in the recording format, with its truth.
    Synth {
        /// The new campaign's folder (must not exist, or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Seed of every random draw.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Rig and campaign parameters (TOML); the defaults are the paper's rig.
        #[arg(long, conflicts_with = "random_rig")]
        config: Option<PathBuf>,
        /// A random rig drawn from the documented ranges (`synth::rig`), by the seed.
        #[arg(long)]
        random_rig: bool,
    },
    /// Measure speed against error and print the tables.
    Bench {
        /// What to measure.
        #[arg(value_enum, default_value = "sim")]
        target: BenchTarget,
        /// Folder for the CSV tables and plots.
        #[arg(long, default_value = "bench")]
        out: PathBuf,
        /// A synthetic campaign with its truth.json (vision and pipeline).
        #[arg(long, default_value = "data-samples")]
        data: PathBuf,
        /// Random rigs to try (robustness), seeds 1..=N.
        #[arg(long, default_value_t = 20)]
        campaigns: u64,
    },
    /// Simulate the lengthening elastica in dimensionless units, from t* = 1.
    Simulate {
        /// Initial uniform curvature at t* = 1 (1/l).
        #[arg(long, default_value_t = 0.001, allow_hyphen_values = true)]
        kappa0: f64,
        /// Last time (l/U).
        #[arg(long, default_value_t = 70.0)]
        t_end: f64,
        /// A fixed time step (l/U); rows at every step.
        #[arg(long, conflicts_with = "tol")]
        dt: Option<f64>,
        /// Adaptive steps to this local error tolerance [default: 2e-5
        /// unless --dt is given].
        #[arg(long)]
        tol: Option<f64>,
        /// Spacing of the output rows with adaptive steps (l/U).
        #[arg(long, default_value_t = simulate::DEFAULT_DT, conflicts_with = "dt")]
        every: f64,
        /// Implicit scheme.
        #[arg(long, value_enum, default_value = "bdf2")]
        scheme: SchemeArg,
        /// Mesh nodes per bending length.
        #[arg(long, default_value_t = simulate::DEFAULT_RESOLUTION)]
        resolution: f64,
        /// The rule on the mesh's intervals [default: the library's].
        #[arg(long, value_enum)]
        space: Option<SpaceArg>,
        /// zeta_perp / zeta_par.
        #[arg(long, default_value_t = 2.0)]
        drag_ratio: f64,

        /// Output CSV: time_star,force_star,energy_star,base_curvature_star,tip_x_star,tip_y_star.
        #[arg(long, default_value = "sim.csv")]
        out: PathBuf,
        /// Also write the centreline at every output step:
        /// time_star,s_star,x_star,y_star,kappa_star.
        #[arg(long)]
        shapes: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    keep_freed_memory();
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each once. The library's errors name their
/// cause in their own message (a report's line holding only the message is
/// whole) and also give it as their `source`: a cause is added only when
/// the text so far does not already end with it (anyhow's `{:#}` printed
/// `... (os error 20): ... (os error 20)`).
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run { config, data, out } => run_campaign(&config, data, out),
        Command::Predict {
            critical_length_um,
            rigidity_n_um2,
            zeta_u_n_per_um,
            critical_ratio,
        } => predict(
            critical_length_um,
            rigidity_n_um2,
            zeta_u_n_per_um,
            critical_ratio,
        ),
        Command::Synth {
            out,
            seed,
            config,
            random_rig,
        } => synth(&out, seed, config.as_deref(), random_rig),
        Command::Bench {
            target,
            out,
            data,
            campaigns,
        } => {
            let all = matches!(target, BenchTarget::All);
            if all || matches!(target, BenchTarget::Sim) {
                bench_sim(&out)?;
            }
            if all || matches!(target, BenchTarget::Vision) {
                bench_vision(&data, &out)?;
            }
            if all || matches!(target, BenchTarget::Pipeline) {
                bench_pipeline(&data, &out)?;
            }
            if all || matches!(target, BenchTarget::Run) {
                bench_run(&data, &out)?;
            }
            if all || matches!(target, BenchTarget::Robustness) {
                bench_robustness(campaigns, &out)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Simulate {
            kappa0,
            t_end,
            dt,
            tol,
            every,
            scheme,
            resolution,
            space,
            drag_ratio,
            out,
            shapes,
        } => {
            let space = match space {
                None => simulate::DEFAULT_SPACE,
                Some(SpaceArg::Trapezoid) => simulate::Space::Trapezoid,
                Some(SpaceArg::HermiteSimpson) => simulate::Space::HermiteSimpson,
            };
            let scheme = match scheme {
                SchemeArg::Euler => Scheme::Euler,
                SchemeArg::Bdf2 => Scheme::Bdf2,
            };
            let params = SimParams {
                kappa0,
                t_end,
                dt: dt.unwrap_or(every),
                tol: match dt {
                    Some(_) => None,
                    None => Some(tol.unwrap_or(simulate::DEFAULT_TOL)),
                },
                scheme,
                resolution,
                space,
                drag_ratio,
            };
            simulate_to(&params, &out, shapes.as_deref())
        }
    }
}

/// The library's [`Progress`] on stderr: a bar per stage (indicatif) on a
/// terminal, one plain line per stage when stderr is a file or a pipe.
enum Bar {
    Tty(indicatif::ProgressBar),
    Plain,
}

impl Bar {
    fn new() -> Self {
        use std::io::IsTerminal;
        if std::io::stderr().is_terminal() {
            Bar::Tty(indicatif::ProgressBar::new(0))
        } else {
            Bar::Plain
        }
    }

    /// The last stage is over.
    fn finish(&self) {
        if let Bar::Tty(bar) = self {
            bar.finish_and_clear();
        }
    }
}

impl Progress for Bar {
    fn start(&self, stage: &str, total: u64) {
        match self {
            Bar::Tty(bar) => {
                let template = if total > 0 {
                    "{msg:>16} [{bar:40}] {pos}/{len} frames, {eta} left"
                } else {
                    "{msg:>16} {spinner} {elapsed}"
                };
                bar.set_style(
                    indicatif::ProgressStyle::with_template(template).expect("valid template"),
                );
                bar.set_length(total);
                bar.set_position(0);
                bar.set_message(stage.to_string());
                if total == 0 {
                    bar.enable_steady_tick(std::time::Duration::from_millis(120));
                }
            }
            Bar::Plain if total > 0 => eprintln!("{stage}: {total} frames"),
            Bar::Plain => eprintln!("{stage}"),
        }
    }
    fn advance(&self, n: u64) {
        if let Bar::Tty(bar) = self {
            bar.inc(n);
        }
    }
    fn message(&self, message: &str) {
        if let Bar::Tty(bar) = self {
            bar.set_message(message.to_string());
        }
    }
}

/// `spaghetti run`: the pipeline, then its outputs.
fn run_campaign(
    config: &Path,
    data: Option<PathBuf>,
    out: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    let mut cfg = if config.exists() || config != Path::new("pipeline.toml") {
        PipelineConfig::load(config)?
    } else {
        PipelineConfig::default()
    };
    if let Some(d) = data {
        cfg.data = d;
    }
    if let Some(o) = out {
        cfg.out = o;
    }
    // The out folder is checked, then held, before any work: a second run
    // into it is refused at once, not after its measuring.
    spaghetti::config::check_out_folder(&cfg.data, &cfg.out)?;
    let folder = spaghetti::outputs::OutFolder::lock(&cfg.out)?;
    let progress = Bar::new();
    let start = std::time::Instant::now();
    let (campaign, _) = spaghetti::pipeline::run_and_write(&cfg, &progress, &folder)?;
    progress.finish();
    let Counts { ok, failed } = campaign.counts();
    for line in
        spaghetti::outputs::terminal::summary_lines(&campaign, start.elapsed().as_secs_f64())
    {
        eprintln!("{line}");
    }
    // 0: everything made; 2: some run failed or a campaign-level result
    // could not be made; 1: nothing (a wrong configuration is an error above).
    Ok(if ok == 0 {
        ExitCode::from(1)
    } else if failed > 0 || !campaign.problems.is_empty() {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// `spaghetti predict`: the paper's trichocyst estimate, either way.
fn predict(
    critical_length_um: Option<f64>,
    rigidity_n_um2: Option<f64>,
    zeta_u_n_per_um: f64,
    critical_ratio: f64,
) -> anyhow::Result<ExitCode> {
    use spaghetti::model;
    match (critical_length_um, rigidity_n_um2) {
        (Some(l), None) => println!(
            "bending rigidity B = (L / c)^3 zeta U = {:.4e} N um^2  (L = {l} um, c = {critical_ratio}, zeta U = {zeta_u_n_per_um:e} N/um)",
            model::rigidity_for(l, zeta_u_n_per_um, critical_ratio)
        ),
        (None, Some(b)) => println!(
            "critical length L = c (B / (zeta U))^(1/3) = {:.4} um  (B = {b:e} N um^2, c = {critical_ratio}, zeta U = {zeta_u_n_per_um:e} N/um)",
            model::critical_length_for(b, zeta_u_n_per_um, critical_ratio)
        ),
        _ => anyhow::bail!("give exactly one of --critical-length-um and --rigidity-n-um2"),
    }
    Ok(ExitCode::SUCCESS)
}

/// `spaghetti synth`: a synthetic campaign with its truth.
fn synth(
    out: &Path,
    seed: u64,
    config: Option<&Path>,
    random_rig: bool,
) -> anyhow::Result<ExitCode> {
    use spaghetti::synth;
    let cfg = match config {
        Some(path) => synth::SynthConfig::load(path)?,
        None if random_rig => synth::rig::random_rig(seed),
        None => synth::SynthConfig::default(),
    };
    let command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    let progress = Bar::new();
    let start = std::time::Instant::now();
    let truth = synth::write_campaign(&cfg, seed, &format!("spaghetti {command}"), out, &progress)?;
    progress.finish();
    let frames: usize = truth.runs.iter().map(|r| r.frames.len()).sum();
    eprintln!(
        "wrote {} runs ({frames} frames) to {} in {:.1} s",
        truth.runs.len(),
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

/// `spaghetti simulate`: the model alone, as CSV.
fn simulate_to(params: &SimParams, out: &Path, shapes: Option<&Path>) -> anyhow::Result<ExitCode> {
    let start = std::time::Instant::now();
    let mut shape_rows: Vec<[f64; 5]> = Vec::new();
    let records = simulate::simulate(params, |_, state| {
        if shapes.is_some() {
            for (s, u) in state.s.iter().zip(&state.nodes).rev() {
                shape_rows.push([state.time, *s, u[X], u[Y], u[KAPPA]]);
            }
        }
    })
    .context("simulation failed")?;
    let elapsed = start.elapsed();
    spaghetti::outputs::write_csv(
        out,
        &[
            "time_star",
            "force_star",
            "energy_star",
            "base_curvature_star",
            "tip_x_star",
            "tip_y_star",
        ],
        records.iter().map(|r| {
            [
                r.time,
                r.force,
                r.energy,
                r.base_curvature,
                r.tip_x,
                r.tip_y,
            ]
        }),
    )?;
    if let Some(path) = shapes {
        spaghetti::outputs::write_csv(
            path,
            &["time_star", "s_star", "x_star", "y_star", "kappa_star"],
            &shape_rows,
        )?;
    }
    let iterations: u32 = records.iter().map(|r| r.newton_iterations).sum();
    let steps: u32 = records.iter().map(|r| r.substeps).sum();
    let (peak_time, peak_force) = spaghetti::physics::buckling::force_peak(&records)
        .context("the simulation wrote no step")?;
    eprintln!(
        "simulated t* = 1 to {} in {:.3} s ({steps} implicit steps, {iterations} Newton iterations); \
         peak force* {peak_force:.4} at t* {peak_time:.3}; wrote {}",
        params.t_end,
        elapsed.as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn bench_sim(out: &std::path::Path) -> anyhow::Result<()> {
    use spaghetti::bench::{self, pareto};
    let reference = bench::sim_reference();
    eprintln!(
        "reference: {} dt {} with {} nodes/l, kappa0 = 0.001, t* = 1 to 70 (single thread)",
        reference.scheme.name(),
        reference.dt,
        reference.resolution
    );
    println!("{}", bench::SimBenchRow::table_header());
    let rows = bench::bench_sim(&reference, &bench::sim_grid(), |row| {
        println!("{}", row.table_line())
    })
    .context("benchmark simulation failed")?;
    let path = out.join("bench_sim.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &bench::SIM_BENCH_HEADER,
        rows.iter().map(|r| r.csv_fields()),
    )?;
    let growth: Vec<f64> = rows.iter().map(|r| r.wall_70_s / r.wall_30_s).collect();
    let mean_growth = growth.iter().sum::<f64>() / growth.len() as f64;
    println!(
        "cost growth t*=30 -> 70: {:.2}x on average (nodes grow like L, so O(L) per step predicts {:.2}x)",
        mean_growth,
        (70.0f64.powi(2) - 1.0) / (30.0f64.powi(2) - 1.0)
    );
    let points: Vec<pareto::Point> = rows
        .iter()
        .map(|r| pareto::Point {
            name: match r.tol {
                Some(tol) => format!(
                    "{} tol {tol:e} {} res {}",
                    r.scheme.name(),
                    r.space.name(),
                    r.resolution
                ),
                None => format!(
                    "{} dt {} {} res {}",
                    r.scheme.name(),
                    r.dt,
                    r.space.name(),
                    r.resolution
                ),
            },
            cost: r.wall_70_s,
            error: r.peak_force_rel_err.abs().max(1e-6),
            default: r.tol == Some(spaghetti::simulate::DEFAULT_TOL)
                && r.space == spaghetti::simulate::DEFAULT_SPACE
                && r.resolution == spaghetti::simulate::DEFAULT_RESOLUTION,
        })
        .collect();
    let on_front = pareto::front_names(&points);
    println!(
        "Pareto front (peak force error against time to t* = 70): {}",
        on_front.join(", ")
    );
    pareto::save(
        &out.join("bench_sim"),
        &pareto::ParetoFigure {
            title: "simulator: peak force error against wall time (t* = 1 to 70)".into(),
            cost_label: "wall time (s)".into(),
            error_label: "|relative peak force error|".into(),
            points: &points,
        },
    )?;
    eprintln!("wrote {} and bench_sim.png/svg", path.display());

    // The tolerance against what it achieves on the hard cases.
    let tolerances = bench::SIM_TOLERANCES;
    println!(
        "\nrequested tolerance against achieved peak force error, t* = 1 to {} \
         (converged: fixed BDF2 dt {} with 8 nodes/l; {} nodes/l at every tolerance)",
        bench::SIM_HARD_T_END,
        bench::SIM_CONVERGED_DT,
        spaghetti::simulate::DEFAULT_RESOLUTION
    );
    let mut header = format!("{:>8} {:>5} {:>10}", "kappa0", "drag", "converged");
    for tol in tolerances {
        header += &format!(" {:>12}", format!("tol {tol:.0e}"));
    }
    println!("{header}");
    let mut line = String::new();
    let tol_rows = bench::bench_sim_tolerance(&tolerances, |r| {
        if r.tol == tolerances[0] {
            line = format!(
                "{:>8.0e} {:>5} {:>10.4}",
                r.kappa0, r.drag_ratio, r.converged_peak
            );
        }
        line += &format!(" {:>+11.4}%", 100.0 * r.peak_rel_err);
        if r.tol == tolerances[tolerances.len() - 1] {
            println!("{line}");
        }
    })
    .context("benchmark simulation failed")?;
    let mut worst = format!("{:>25}", "worst |error|");
    let mut steps = format!("{:>25}", "mean steps tried");
    let mut wall = format!("{:>25}", "t* 1-70, kappa0 1e-3 (s)");
    let wall_70 = |tol: f64| {
        rows.iter()
            .find(|r| r.tol == Some(tol))
            .map_or(f64::NAN, |r| r.wall_70_s)
    };
    for tol in tolerances {
        let of: Vec<&bench::SimToleranceRow> = tol_rows.iter().filter(|r| r.tol == tol).collect();
        let w = of.iter().map(|r| r.peak_rel_err.abs()).fold(0.0, f64::max);
        let n = of.iter().map(|r| f64::from(r.steps)).sum::<f64>() / of.len() as f64;
        worst += &format!(" {:>11.4}%", 100.0 * w);
        steps += &format!(" {n:>12.0}");
        wall += &format!(" {:>12.3}", wall_70(tol));
    }
    println!("{worst}\n{steps}\n{wall}");
    let fixed = rows
        .iter()
        .find(|r| {
            r.tol.is_none()
                && r.dt == 0.04
                && r.resolution == 3.0
                && r.space == spaghetti::simulate::Space::HermiteSimpson
        })
        .map_or(f64::NAN, |r| r.wall_70_s);
    println!("fixed BDF2 dt 0.04 (the former default), t* 1-70: {fixed:.3} s");
    let path = out.join("bench_sim_tol.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &bench::SIM_TOLERANCE_HEADER,
        tol_rows.iter().map(|r| r.csv_fields()),
    )?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

fn bench_run(data: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
    use spaghetti::bench::run;
    let scratch = tempfile::tempdir()?;
    println!(
        "{:>7} {:>7} {:>9} {:>9} {:>7}   stages (s): measure+fit, friction, scaling, model, outputs",
        "threads", "frames", "decode s", "run s", "ratio"
    );
    let mut rows = Vec::new();
    for threads in [1, 2] {
        let r = run::bench_run(data, scratch.path(), threads, 5).map_err(anyhow::Error::msg)?;
        let s = &r.stages;
        println!(
            "{:>7} {:>7} {:>9.3} {:>9.3} {:>7.3}   {:.3}, {:.3}, {:.3}, {:.3}, {:.3}",
            r.threads,
            r.frames,
            r.decode_s,
            r.run_s,
            r.ratio,
            s.measure_and_fit_s,
            s.friction_s,
            s.scaling_s,
            s.simulation_s,
            s.outputs_s
        );
        rows.push(r);
    }
    let path = out.join("bench_run.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &["threads", "frames", "decode_s", "run_s", "ratio"],
        rows.iter().map(|r| {
            vec![
                r.threads.to_string(),
                r.frames.to_string(),
                format!("{:.4}", r.decode_s),
                format!("{:.4}", r.run_s),
                format!("{:.4}", r.ratio),
            ]
        }),
    )?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

fn bench_vision(data: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
    use spaghetti::bench::vision;
    let dataset = spaghetti::recording::Dataset::open(data)?;
    println!(
        "{:>7} {:>7} {:>12} {:>12} {:>7} {:>14} {:>15}",
        "threads", "frames", "decode f/s", "vision f/s", "ratio", "untraced f/s", "untraced ratio"
    );
    let mut rows = Vec::new();
    for threads in [1, 2] {
        let r = vision::bench_vision(&dataset, threads, 5).map_err(anyhow::Error::msg)?;
        println!(
            "{:>7} {:>7} {:>12.0} {:>12.0} {:>7.2} {:>14.0} {:>15.2}",
            r.threads,
            r.frames,
            r.decode_fps,
            r.vision_fps,
            r.ratio(),
            r.untraced_fps,
            r.untraced_ratio
        );
        rows.push(r);
    }
    let path = out.join("bench_vision.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &[
            "threads",
            "frames",
            "decode_frames_per_s",
            "vision_frames_per_s",
            "ratio",
            "untraced_frames_per_s",
            "untraced_ratio",
        ],
        rows.iter().map(|r| {
            vec![
                r.threads.to_string(),
                r.frames.to_string(),
                format!("{:.1}", r.decode_fps),
                format!("{:.1}", r.vision_fps),
                format!("{:.3}", r.ratio()),
                format!("{:.1}", r.untraced_fps),
                format!("{:.3}", r.untraced_ratio),
            ]
        }),
    )?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

fn bench_pipeline(data: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
    use spaghetti::bench::{pareto, pipeline};
    let dataset = spaghetti::recording::Dataset::open(data)?;
    let truth_path = data.join("truth.json");
    let truth: spaghetti::synth::truth::Truth = serde_json::from_str(
        &std::fs::read_to_string(&truth_path)
            .with_context(|| format!("{}", truth_path.display()))?,
    )
    .with_context(|| format!("{}", truth_path.display()))?;
    println!("{}", pipeline::Row::table_header());
    let mut rows = Vec::new();
    for setting in pipeline::grid() {
        let row =
            pipeline::bench_setting(&dataset, &truth, &setting).map_err(anyhow::Error::msg)?;
        println!("{}", row.table_line());
        rows.push(row);
    }
    let path = out.join("bench_pipeline.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &pipeline::HEADER,
        rows.iter().map(|r| r.fields()),
    )?;
    type Metric = fn(&pipeline::Row) -> f64;
    let metrics: [(&str, &str, &str, Metric); 2] = [
        (
            "bench_pipeline_energy",
            "pipeline: energy error against time",
            "energy RMS relative error",
            |r| r.energy_rel_rms,
        ),
        (
            "bench_pipeline_centreline",
            "pipeline: centreline error against time",
            "centreline RMS error (px)",
            |r| r.centreline_rms_px,
        ),
    ];
    for (stem, title, label, metric) in metrics {
        let points: Vec<pareto::Point> = rows
            .iter()
            .map(|r| pareto::Point {
                name: r.name.clone(),
                cost: r.wall_s,
                error: metric(r).max(1e-6),
                default: r.default,
            })
            .collect();
        let on_front = pareto::front_names(&points);
        println!(
            "Pareto front of {label} against wall time: {}",
            on_front.join(", ")
        );
        pareto::save(
            &out.join(stem),
            &pareto::ParetoFigure {
                title: title.into(),
                cost_label: "wall time, all runs (s)".into(),
                error_label: label.into(),
                points: &points,
            },
        )?;
    }
    // Every error at once: the time and all four errors against truth.
    let objectives: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            vec![
                r.wall_s,
                r.centreline_rms_px,
                r.energy_rel_rms,
                r.zeta_rel_err,
                r.critical_abs_err,
            ]
        })
        .collect();
    let kept: Vec<&str> = rows
        .iter()
        .zip(pareto::non_dominated(&objectives))
        .filter(|(_, kept)| *kept)
        .map(|(r, _)| r.name.as_str())
        .collect();
    println!(
        "Not beaten in time and all four errors at once: {}",
        kept.join(", ")
    );
    eprintln!("wrote {} and its plots", path.display());
    Ok(())
}

fn bench_robustness(campaigns: u64, out: &Path) -> anyhow::Result<()> {
    use spaghetti::bench::robustness;
    let work = tempfile::tempdir()?;
    println!("{}", robustness::table_header());
    let mut rows = Vec::new();
    for seed in 1..=campaigns {
        match robustness::score_rig(seed, work.path()) {
            Ok(r) => {
                println!("{}", r.table_line());
                rows.push(r);
            }
            Err(e) => println!("{seed:>5} failed: {e}"),
        }
        // Each rig's frames are deleted once scored (disk).
        let _ = std::fs::remove_dir_all(work.path().join(format!("rig{seed}")));
    }
    let dist = |name: &str, unit: &str, v: Vec<f64>| {
        let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return println!("{name:>28}: none");
        }
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name:>28}: median {:.4}{unit}, 90 % {:.4}{unit}, max {:.4}{unit} (n = {})",
            q(0.5),
            q(0.9),
            v[v.len() - 1],
            v.len()
        );
    };
    dist(
        "|zeta error| (%)",
        "",
        rows.iter().map(|r| 100.0 * r.zeta_rel_err.abs()).collect(),
    );
    dist(
        "zeta half-width (%)",
        "",
        rows.iter().map(|r| 100.0 * r.zeta_half_width).collect(),
    );
    dist(
        "sync error - limit (frames)",
        "",
        rows.iter()
            .map(|r| r.sync_err_frames - r.sync_limit_frames)
            .collect(),
    );
    dist(
        "critical length error (l)",
        "",
        rows.iter().map(|r| r.critical_err).collect(),
    );
    dist(
        "energy after buckling (%)",
        "",
        rows.iter().map(|r| 100.0 * r.energy_after_rms).collect(),
    );
    dist(
        "spurious energy (B/l)",
        "",
        rows.iter().map(|r| r.spurious_max_star).collect(),
    );
    let covered = rows.iter().filter(|r| r.zeta_covered).count();
    let [ci, cn] = rows.iter().fold([0, 0], |a, r| {
        [a[0] + r.critical_covered[0], a[1] + r.critical_covered[1]]
    });
    let lost: usize = rows.iter().map(|r| r.runs - r.runs_ok).sum();
    let wrong: usize = rows.iter().map(|r| r.critical_wrong).sum();
    println!(
        "zeta's 95 % interval holds the truth on {covered} of {} rigs; critical-length intervals {ci} of {cn}; runs lost {lost}; buckling missed or invented {wrong}",
        rows.len()
    );
    let path = out.join("bench_robustness.csv");
    spaghetti::outputs::write_csv_fields(
        &path,
        &[
            "seed",
            "fps",
            "exposure_fraction",
            "runs",
            "runs_ok",
            "zeta_rel_err",
            "zeta_covered",
            "zeta_half_width",
            "sync_err_frames",
            "sync_limit_frames",
            "critical_err_star",
            "critical_wrong",
            "energy_after_rel_rms",
            "spurious_max_star",
        ],
        rows.iter().map(|r| {
            vec![
                r.seed.to_string(),
                r.fps.to_string(),
                r.exposure_fraction.to_string(),
                r.runs.to_string(),
                r.runs_ok.to_string(),
                r.zeta_rel_err.to_string(),
                r.zeta_covered.to_string(),
                r.zeta_half_width.to_string(),
                r.sync_err_frames.to_string(),
                r.sync_limit_frames.to_string(),
                r.critical_err.to_string(),
                r.critical_wrong.to_string(),
                r.energy_after_rms.to_string(),
                r.spurious_max_star.to_string(),
            ]
        }),
    )?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Let glibc keep freed memory (up to 32 MB at the top of a heap, and
/// blocks up to 32 MB served from the heaps rather than mapped one by one).
/// By default it hands memory back to the kernel as soon as 128 kB are
/// free at a heap's top, and maps large blocks afresh (a frame's pixels
/// are 248 kB at 192 x 322 px, a figure's raster 1.6 MB), so their pages
/// were faulted in again, zeroed by the kernel. On data-samples:
/// 22 000 page faults without these settings against 5 100 with them,
/// and about a tenth more CPU for `spaghetti run` (1641 against 1481 ms,
/// means of three, alternating); peak memory 24.5 MB without, 26.6 MB
/// with (24 MB on two runs of 8.5 and 3.6 million DAQ lines).
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets tunables of glibc's allocator, before any
    // other thread exists.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
    }
}
