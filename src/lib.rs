#![warn(missing_docs)]
//! `spaghetti`: the inverse spaghetti problem, an elastic wire extruded at
//! constant speed into a very viscous fluid.
//!
//! The modules follow the data, from a recording to its report:
//! [`config`] (`pipeline.toml`), [`recording`] (the recording format, the
//! DAQ log, the frames, the LED sync and the force), [`vision`] (background
//! and centreline tracing), [`measure`] (one run streamed, frame by frame),
//! [`physics`] (geometry, modes, fits, energy), [`campaign`] (friction,
//! scaling, master curves), [`model`] (the simulator against the campaign)
//! and [`outputs`] (files, figures, report). [`pipeline`] is the stage
//! sequence of `spaghetti run`, written once; it hands what it makes
//! ([`results`]) to a sink, the writer of [`outputs`] for `spaghetti run`,
//! and neither of the two knows the other. [`progress`] is where long work
//! reports how far it is. [`simulate`] is the built-in simulator.
//! [`synth`] (synthetic campaigns with ground truth) and
//! [`bench`](mod@bench) (speed against error) are leaves: no other module
//! uses them.

pub mod bench;
pub mod campaign;
pub mod cli;
pub mod config;
pub mod measure;
pub mod model;
pub mod outputs;
pub mod physics;
pub mod pipeline;
pub mod progress;
pub mod recording;
pub mod results;
pub mod simd;
pub mod simulate;
pub mod stats;
pub mod study;
pub mod synth;
pub mod toml_file;
pub mod validate;
pub mod vision;
