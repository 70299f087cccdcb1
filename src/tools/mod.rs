//! One command each, reading a run or a world: bench, fit, repr score, trace, perturb, world, theory, describe.

pub mod bench;
pub mod describe;
pub mod fit;
pub mod panels;
pub mod perturb;
pub mod repr_score;
pub mod snapshot;
pub mod theory;
pub mod trace;
pub mod world;
