//! Every process-level test of rrr, in one binary: the real processes,
//! iceoryx2, the CLIs and the scripts. One module per concern; each test
//! has its own iceoryx2 prefix and output directory.
//!
//! `scripts/test.sh --quick` runs the CLI checks (`config`, `plant_cli`,
//! `controller_cli`, `monitor`) and one lockstep trio (`trio::quick_`);
//! `scripts/test.sh` runs them all.

mod alloc;
mod bench;
mod compare;
mod config;
mod config_fuzz;
mod controller_cli;
mod exclusive;
mod faults;
mod foxglove;
mod laws;
mod live_page;
mod monitor;
mod observability;
mod paper;
mod parallel;
mod pipeline;
mod plant_cli;
mod plot;
mod python;
mod recording;
mod report;
mod split;
mod split_ns;
mod supervision;
mod trio;
