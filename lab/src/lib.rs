//! Offline work on the rrr system, for the experimenter: the in-process
//! closed loop (plant and controller libraries stepped in one process),
//! calibration and β sweeps, the figures of a run, the paper's
//! reproduction, the fault campaign, and the one trio launcher (`launch`) that
//! every run of the three processes goes through.
//!
//! It calls the plant's and the controller's own functions (eq. 21b, the
//! observer model, the plant) rather than copying them.

#![forbid(unsafe_code)]

pub mod closed_loop;
pub mod compare;
pub use rrr_common::csv;
pub mod chart;
pub mod faults;
pub mod flex_fit;
pub mod launch;
pub mod loop_analysis;
pub mod loop_shape;
pub mod margins;
pub mod msg_layout;
pub mod paper;
pub mod recover;
pub mod run_figures;
pub mod soak;
pub mod split;
pub mod welch;

pub use closed_loop::*;
