//! `spaghetti`: the inverse spaghetti problem, an elastic wire extruded at
//! constant speed into a very viscous fluid.
//!
//! The crate holds the built-in simulator ([`simulate`]: a lengthening
//! elastica with resistive-force drag, solved as a boundary-value problem at
//! every implicit time step), its benchmark ([`bench`]), the recording format
//! ([`format`]), synthetic campaigns with ground truth ([`synth`]), figures
//! ([`plot`]) and the writers of outputs ([`output`]).

pub mod bench;
pub mod compare;
pub mod energy;
pub mod fit;
pub mod force;
pub mod format;
pub mod friction;
pub mod geometry;
pub mod master;
pub mod measure;
pub mod modes;
pub mod output;
pub mod pipeline;
pub mod plot;
pub mod recording;
pub mod report;
pub mod simd;
pub mod simulate;
pub mod sync;
pub mod synth;
pub mod vision;
