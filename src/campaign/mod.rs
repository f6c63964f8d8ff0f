//! What only a whole campaign gives: the friction coefficient from the slow
//! runs ([`friction`], a naturally curved wire's pull from [`pull`]), each run's scaling by its bending length, and the
//! master curves with their collapse ([`master`]).

pub mod friction;
pub mod master;
pub mod pull;
pub mod scaling;
