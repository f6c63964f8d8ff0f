//! The `spaghetti` command line: a thin layer over the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use spaghetti::cli::{Cli, Command};
use spaghetti::config::PipelineConfig;
use spaghetti::pipeline::Counts;
use spaghetti::progress::Bar;
use spaghetti::simulate::elastica::{KAPPA, X, Y};
use spaghetti::simulate::{self, SimParams};

fn main() -> ExitCode {
    keep_freed_memory();
    // clap's own exit status for a bad command line is 2, which here means
    // "some outputs made": a command line that cannot be run is 1.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::FAILURE
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match run(cli) {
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
            critical_ratio_spread,
        } => predict(
            critical_length_um,
            rigidity_n_um2,
            zeta_u_n_per_um,
            critical_ratio,
            critical_ratio_spread,
        ),
        Command::Synth {
            out,
            seed,
            config,
            random_rig,
            curved,
        } => synth(&out, seed, config.as_deref(), (random_rig, curved)),
        Command::Bench {
            target,
            out,
            data,
            campaigns,
        } => {
            spaghetti::bench::command(target, &data, &out, campaigns)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Validate {
            data,
            out,
            config,
            twins,
            seed,
        } => validate(&config, data, &out, twins, seed),
        Command::Study { outs, out } => study(&outs, &out),
        Command::Simulate(args) => simulate_to(&args.params(), &args.out, args.shapes.as_deref()),
    }
}

/// `pipeline.toml` at `config`; the built-in defaults, said on stderr, when
/// `config` is the default file and it is not there.
fn load_config(config: &Path) -> anyhow::Result<PipelineConfig> {
    if config.exists() || config != Path::new("pipeline.toml") {
        return Ok(PipelineConfig::load(config)?);
    }
    // The default config looked for and not there: run on the defaults,
    // saying so (a user who meant their own file sees it was not read).
    let d = PipelineConfig::default();
    eprintln!(
        "note: no pipeline.toml in this folder: every setting at its built-in default \
         (data = \"{}\", out = \"{}\", the rest as README's pipeline.toml lists them); \
         --config names another file",
        d.data.display(),
        d.out.display()
    );
    Ok(d)
}

/// `spaghetti validate`: the campaign's twins scored, the table printed.
fn validate(
    config: &Path,
    data: PathBuf,
    out: &Path,
    twins: u64,
    seed: u64,
) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(config)?;
    cfg.data = data;
    let progress = Bar::new();
    let v = spaghetti::validate::validate(&cfg, out, twins, seed, &progress)?;
    progress.finish();
    for line in spaghetti::validate::summary_lines(&v, out) {
        println!("{line}");
    }
    Ok(if v.scores.iter().all(|s| s.1.is_ok()) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// `spaghetti study`: the campaigns read, the study written, its closing
/// lines on stdout.
fn study(outs: &[PathBuf], out: &Path) -> anyhow::Result<ExitCode> {
    let progress = Bar::new();
    let s = spaghetti::study::study(outs, out, &progress)?;
    spaghetti::study::write::write(&s, out)?;
    progress.finish();
    for line in spaghetti::study::write::summary_lines(&s, out) {
        println!("{line}");
    }
    Ok(if s.skipped.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// `spaghetti run`: the pipeline, then its outputs.
fn run_campaign(
    config: &Path,
    data: Option<PathBuf>,
    out: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    let mut cfg = load_config(config)?;
    if let Some(d) = data {
        cfg.data = d;
    }
    if let Some(o) = out {
        cfg.out = o;
    }
    let progress = Bar::new();
    let start = std::time::Instant::now();
    let campaign =
        spaghetti::pipeline::run_into(&cfg, &progress, &mut spaghetti::outputs::Output::new())?;
    progress.finish();
    let Counts { ok, failed } = campaign.counts();
    // The results on stdout, the progress and diagnostics on stderr:
    // `spaghetti run > log.txt` keeps the summary.
    for line in
        spaghetti::outputs::terminal::summary_lines(&campaign, start.elapsed().as_secs_f64())
    {
        println!("{line}");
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

/// `spaghetti predict`: the paper's trichocyst estimate, either way, with
/// the range of L_cr / l = `ratio` +/- `spread` (clap has refused
/// non-positive inputs and asked for exactly one of the two).
fn predict(
    critical_length_um: Option<f64>,
    rigidity_n_um2: Option<f64>,
    zeta_u: f64,
    ratio: f64,
    spread: f64,
) -> anyhow::Result<ExitCode> {
    let given = match (critical_length_um, rigidity_n_um2) {
        (Some(l), None) => spaghetti::model::Given::CriticalLengthUm(l),
        (None, Some(b)) => spaghetti::model::Given::RigidityNUm2(b),
        _ => anyhow::bail!("give exactly one of --critical-length-um and --rigidity-n-um2"),
    };
    let answer =
        spaghetti::model::predict(given, zeta_u, ratio, spread).map_err(anyhow::Error::msg)?;
    println!("{answer}");
    Ok(ExitCode::SUCCESS)
}

/// `spaghetti synth`: a synthetic campaign with its truth.
fn synth(
    out: &Path,
    seed: u64,
    config: Option<&Path>,
    (random_rig, curved): (bool, bool),
) -> anyhow::Result<ExitCode> {
    use spaghetti::synth;
    let cfg = match config {
        Some(path) => synth::SynthConfig::load(path)?,
        None if random_rig && curved => synth::rig::random_curved_rig(seed),
        None if random_rig => synth::rig::random_rig(seed),
        None => synth::SynthConfig::default(),
    };
    let command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    let progress = Bar::new();
    let start = std::time::Instant::now();
    let truth = synth::write_campaign(&cfg, seed, &format!("spaghetti {command}"), out, &progress)?;
    progress.finish();
    let frames: usize = truth.runs.iter().map(|r| r.frames.len()).sum();
    println!(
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
    spaghetti::outputs::tables::write_simulation(out, &records)?;
    if let Some(path) = shapes {
        spaghetti::outputs::tables::write_shapes(path, &shape_rows)?;
    }
    let iterations: u32 = records.iter().map(|r| r.newton_iterations).sum();
    let steps: u32 = records.iter().map(|r| r.substeps).sum();
    let (peak_time, peak_force) = spaghetti::physics::buckling::force_peak(&records)
        .context("the simulation wrote no step")?;
    println!(
        "simulated t* = 1 to {} in {:.3} s ({steps} implicit steps, {iterations} Newton iterations); \
         peak force* {peak_force:.4} at t* {peak_time:.3}; wrote {}",
        params.t_end,
        elapsed.as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Let glibc keep freed memory (up to 32 MB at the top of a heap, and
/// blocks up to 32 MB served from the heaps rather than mapped one by
/// one): frames and figures' rasters are allocated and freed over and
/// over, and by default each one's pages were handed back to the kernel
/// and faulted in again, zeroed (docs/benchmarks.md, session 8).
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets tunables of glibc's allocator, before any
    // other thread exists.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
    }
}
