//! Benchmarks that print tables of speed against error and write them as
//! CSV ([`table`], one pattern for all): the simulator ([`sim`]), the
//! vision stage against decoding alone ([`vision`]), the whole run against
//! decoding alone ([`run`]), the pipeline's settings against a campaign's
//! truth ([`pipeline`]) and random rigs against theirs ([`robustness`]),
//! with Pareto fronts ([`pareto`]). Each module's `command` is what
//! `spaghetti bench <target>` runs.

pub mod codec;
pub mod pareto;
pub mod pipeline;
pub mod robustness;
pub mod run;
pub mod sim;
pub mod table;
pub mod vision;

use std::path::Path;

/// What `spaghetti bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// The simulator: scheme, dt and resolution against the converged
    /// reference (about 40 s on 2 cores).
    Sim,
    /// Frames per second: decoding alone against decoding and the vision
    /// stage, 1 and 2 threads (about 10 s).
    Vision,
    /// The pipeline's settings against the campaign's truth (about 15 s).
    Pipeline,
    /// The pipeline on random rigs, each against its truth (about 10 s a
    /// rig: 3 to 4 min for the default 20).
    Robustness,
    /// The same random rigs with naturally curved wires (0.1 to 0.5 /l),
    /// each against its truth (as long).
    RobustnessCurved,
    /// The whole `run` against decoding its frames alone, 1 and 2 threads
    /// (about 5 s).
    Run,
    /// Video codecs against the truth: data-samples and two random rigs
    /// as FFV1, H.264 and MJPEG (needs ffmpeg; about 3 min).
    Codec,
    /// All of them (about 8 min).
    All,
}

/// `spaghetti bench <target>`: the tables printed, their CSVs and figures
/// into `out`; `data` is the campaign (with its truth.json) of the vision,
/// pipeline and run targets, `campaigns` the random rigs' count.
pub fn command(target: Target, data: &Path, out: &Path, campaigns: u64) -> anyhow::Result<()> {
    let all = target == Target::All;
    if all || target == Target::Sim {
        sim::command(out)?;
    }
    if all || target == Target::Vision {
        vision::command(data, out)?;
    }
    if all || target == Target::Pipeline {
        pipeline::command(data, out)?;
    }
    if all || target == Target::Run {
        run::command(data, out)?;
    }
    if all || target == Target::Robustness {
        robustness::command(campaigns, out, false)?;
    }
    if target == Target::RobustnessCurved {
        robustness::command(campaigns, out, true)?;
    }
    if all || target == Target::Codec {
        codec::command(data, out)?;
    }
    Ok(())
}
