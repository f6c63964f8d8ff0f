//! `spaghetti`: the inverse spaghetti problem, an elastic wire extruded at
//! constant speed into a very viscous fluid.
//!
//! The crate holds the built-in simulator ([`simulate`]: a lengthening
//! elastica with resistive-force drag, solved as a boundary-value problem at
//! every implicit time step), its benchmark ([`bench`]), and the writers of
//! its outputs ([`output`]).

pub mod bench;
pub mod output;
pub mod simulate;
