//! Shared vocabulary of the rrr system: the RRR robot model (eq. 1), the
//! reference motion (Fig. 4) and the experiment configuration.
//!
//! Everything here is pure computation without IO, so that the plant, the
//! controller and the in-process loop run exactly the same arithmetic.
//! Unsafe code lives only in `rt`, `alloc` and `transport`, each block with
//! its SAFETY comment.

#![deny(unsafe_code)]

#[allow(unsafe_code)]
pub mod alloc;
pub mod chain;
pub mod cli;
pub mod clock;
pub mod config;
pub mod csv;
pub mod faults;
pub mod hgrm;
pub mod lcg;
pub mod msg;
pub mod reference;
pub mod robot;
#[allow(unsafe_code)]
pub mod rt;
pub mod run_report;
pub mod sidecar;
pub mod trajectory_csv;
#[allow(unsafe_code)]
pub mod transport;
pub mod urdf;
pub mod watch;

pub use config::{Config, ConfigError};
pub use reference::Reference;
pub use robot::{Friction, Robot};

/// Number of actuated joints of the RRR robot (Table I).
pub const N_JOINTS: usize = 3;
