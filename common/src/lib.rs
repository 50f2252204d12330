//! Shared vocabulary of the rrr system: the RRR robot model (eq. 1), the
//! reference motion (Fig. 4) and the experiment configuration.
//!
//! Everything here is pure computation without IO, so that the plant, the
//! controller and the in-process loop run exactly the same arithmetic.

pub mod alloc;
pub mod cli;
pub mod config;
pub mod hgrm;
pub mod msg;
pub mod record;
pub mod reference;
pub mod report;
pub mod robot;
pub mod rt;
pub mod transport;

pub use config::{Config, ConfigError};
pub use reference::Reference;
pub use robot::{Friction, Robot};

/// Number of actuated joints of the RRR robot (Table I).
pub const N_JOINTS: usize = 3;
