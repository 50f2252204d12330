//! Every message of the trio, defined once. Plain `#[repr(C)]` payloads
//! for zero-copy iceoryx2 services (made sendable in [`crate::transport`]);
//! each one's iceoryx2 type name carries the layout version, so that a
//! mismatched peer fails with a clear error instead of reading garbage.
//! Size and alignment of every message are checked at compile time, so the
//! hand-written padding cannot drift.
//!
//! Times are CLOCK_MONOTONIC nanoseconds, shared by all processes on the
//! host. Simulation time is k·Ts and never comes from these clocks.

/// Bumped whenever any payload's layout changes. A macro, because the
/// type names are built from it by `concat!`, which takes only literals.
macro_rules! layout_version {
    () => {
        2
    };
}

pub const LAYOUT_VERSION: u32 = layout_version!();

/// Size, alignment and iceoryx2 type name (`rrr::<Type>/v<LAYOUT_VERSION>`)
/// of one message.
macro_rules! layout {
    ($t:ident, size $size:expr, align $align:expr) => {
        const _: () = assert!(core::mem::size_of::<$t>() == $size);
        const _: () = assert!(core::mem::align_of::<$t>() == $align);
        impl $t {
            pub const TYPE_NAME: &'static str =
                concat!("rrr::", stringify!($t), "/v", layout_version!());
        }
    };
}

/// `EncoderMsg::flags` and `PlantTelemetry::flags`: the experiment is over;
/// `k` is the number of samples that ran.
pub const FLAG_END_OF_RUN: u32 = 1 << 0;
/// `PlantTelemetry::flags`: τ(k) missed the command deadline, τ(k−1) was held.
pub const FLAG_DEADLINE_MISS: u32 = 1 << 1;
/// `PlantTelemetry::flags`: a torque was clipped (per joint in `saturated`).
pub const FLAG_SATURATED: u32 = 1 << 2;
/// `PlantTelemetry::flags`: no supervisor was connected at this tick.
pub const FLAG_NO_SUPERVISOR: u32 = 1 << 3;
/// `ControllerTelemetry::flags`: y(k) arrived (else a prediction-only step).
pub const FLAG_MEASURED: u32 = 1 << 4;
/// `PlantTelemetry::flags` / `EncoderMsg::flags`: the plant stopped early
/// (termination signal or lost controller); `k` is the last tick + 1.
pub const FLAG_ABORTED: u32 = 1 << 5;

/// `PlantTelemetry::flags`: the watchdog brakes (τ = −b·q̇), latched.
pub const FLAG_BRAKING: u32 = 1 << 6;
/// `PlantTelemetry::flags`: y(k) was dropped by fault injection.
pub const FLAG_SAMPLE_DROPPED: u32 = 1 << 7;
/// `PlantTelemetry::flags`: τ(k) was rejected (NaN, ±inf or beyond 10× the limits).
pub const FLAG_COMMAND_REJECTED: u32 = 1 << 8;
/// `PlantTelemetry::flags`: τ(k) was dropped by fault injection.
pub const FLAG_COMMAND_DROPPED: u32 = 1 << 9;

/// Controller mode reported in `TorqueMsg::mode`.
pub const MODE_TRACKING: u32 = 0;
pub const MODE_SAFE_STOP: u32 = 1;

/// Supervisor command in `SupervisorMsg::command`.
pub const COMMAND_RUN: u32 = 0;
pub const COMMAND_SAFE_STOP: u32 = 1;

/// `<prefix>/encoder`: y(k) from the plant to the controller.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct EncoderMsg {
    pub k: u64,
    /// Ideal time of tick k: t0 + k·Ts.
    pub tick_ns: u64,
    /// When the plant published this sample.
    pub publish_ns: u64,
    /// y(k) = counts × resolution \[rad\], the position of sample k − p.
    pub y: [f64; 3],
    pub counts: [i64; 3],
    /// Encoder step Δ \[rad\].
    pub resolution: f64,
    pub flags: u32,
    pub _pad: u32,
}

/// `<prefix>/torque`: τ(k) from the controller to the plant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct TorqueMsg {
    /// The k of the sample this command answers.
    pub k: u64,
    /// When the controller received y(k).
    pub recv_ns: u64,
    /// When it sent τ(k).
    pub send_ns: u64,
    /// The encoder sample's publish time, echoed for the round trip.
    pub sample_publish_ns: u64,
    pub tau: [f64; 3],
    /// Controller compute time for this sample.
    pub compute_ns: u64,
    pub mode: u32,
    pub _pad: u32,
}

/// `<prefix>/telemetry/plant`: the truth, and what the plant did at tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct PlantTelemetry {
    /// Per-stream sequence number: gaps count lost telemetry.
    pub seq: u64,
    pub k: u64,
    pub tick_ns: u64,
    /// Wake-up lateness of tick k against its ideal time \[ns\].
    pub tick_lateness_ns: i64,
    pub publish_ns: u64,
    /// When τ(k) arrived at the plant (0: missed).
    pub cmd_recv_ns: u64,
    /// Copied from the command: controller receive and send times.
    pub ctrl_recv_ns: u64,
    pub ctrl_send_ns: u64,
    pub ctrl_compute_ns: u64,
    /// y(k) as published.
    pub y: [f64; 3],
    /// q_r(k) the plant's copy of the reference (for the record).
    pub q_r: [f64; 3],
    /// True q(k) and q̇(k) at the tick, before τ(k) acts.
    pub q: [f64; 3],
    pub qd: [f64; 3],
    /// τ(k) as commanded (τ(k−1) when missed) and as applied after saturation.
    pub tau_cmd: [f64; 3],
    pub tau_applied: [f64; 3],
    pub saturated: [u8; 3],
    pub _pad0: [u8; 5],
    /// Deadline misses and late (discarded) commands so far.
    pub deadline_misses: u64,
    pub late_commands: u64,
    /// Fault counters so far: samples not published, commands lost, commands rejected.
    pub dropped_samples: u64,
    pub dropped_commands: u64,
    pub rejected_commands: u64,
    /// First k of dynamic braking, −1 while not braking.
    pub brake_k: i64,
    /// Heap allocations the plant loop made since it started (must stay 0).
    pub loop_allocations: u64,
    pub flags: u32,
    pub _pad1: u32,
}

/// What the controller computed at sample k, per joint: one definition for
/// its output, its telemetry and the record.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct ControlSignals {
    /// ē(k), ē̇(k), v̄(k) of the observer, eq. (13) \[rad, rad/s, rad/s²\].
    pub e_bar: [f64; 3],
    pub ed_bar: [f64; 3],
    pub v_bar: [f64; 3],
    /// s(k) of eq. (15) \[rad/s\] (for PD too, with the DSMC's λ).
    pub s: [f64; 3],
    /// Half-width of S^rs, eq. (19a) \[rad/s\].
    pub s_bound: [f64; 3],
    /// u*(k) of eq. (17) \[rad/s²\] and the torque τ(k) of eq. (2) \[Nm\].
    pub u_star: [f64; 3],
    pub tau: [f64; 3],
    /// y(k) − q̄(k−p): the reconstruction check of section IV \[rad\].
    pub reconstruction: [f64; 3],
    /// q_r(k) in effect: the experiment's, or the stop profile's after a safe stop.
    pub q_r: [f64; 3],
}

impl ControlSignals {
    /// Signals of a sample the controller did not answer.
    pub const NAN: Self = Self {
        e_bar: [f64::NAN; 3],
        ed_bar: [f64::NAN; 3],
        v_bar: [f64::NAN; 3],
        s: [f64::NAN; 3],
        s_bound: [f64::NAN; 3],
        u_star: [f64::NAN; 3],
        tau: [f64::NAN; 3],
        reconstruction: [f64::NAN; 3],
        q_r: [f64::NAN; 3],
    };
}

/// `<prefix>/telemetry/controller`: the controller's view at sample k.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct ControllerTelemetry {
    pub seq: u64,
    pub k: u64,
    pub recv_ns: u64,
    pub send_ns: u64,
    /// Time from the encoder publish to the controller's wake-up \[ns\].
    pub wake_latency_ns: u64,
    pub compute_ns: u64,
    pub signals: ControlSignals,
    /// k at which the controlled stop began, −1 while tracking.
    pub safe_stop_k: i64,
    /// Samples the controller saw missing so far (prediction-only steps).
    pub gaps: u64,
    pub loop_allocations: u64,
    pub mode: u32,
    pub flags: u32,
}

/// `<prefix>/supervisor`: command and heartbeat to plant and controller.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct SupervisorMsg {
    pub seq: u64,
    pub heartbeat_ns: u64,
    /// Last plant / controller telemetry k received, −1 for none: credit
    /// for the lockstep plant, which never runs further ahead than the
    /// supervisor's buffers hold.
    pub ack_plant_k: i64,
    pub ack_controller_k: i64,
    pub command: u32,
    /// Joint that triggered a safe stop (or u32::MAX).
    pub joint: u32,
}

layout!(EncoderMsg, size 88, align 8);
layout!(TorqueMsg, size 72, align 8);
layout!(PlantTelemetry, size 288, align 8);
layout!(ControllerTelemetry, size 296, align 8);
const _: () = assert!(core::mem::size_of::<ControlSignals>() == 9 * 24);
layout!(SupervisorMsg, size 40, align 8);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_carry_the_layout_version() {
        for (name, t) in [
            (EncoderMsg::TYPE_NAME, "EncoderMsg"),
            (TorqueMsg::TYPE_NAME, "TorqueMsg"),
            (PlantTelemetry::TYPE_NAME, "PlantTelemetry"),
            (ControllerTelemetry::TYPE_NAME, "ControllerTelemetry"),
            (SupervisorMsg::TYPE_NAME, "SupervisorMsg"),
        ] {
            assert_eq!(name, format!("rrr::{t}/v{LAYOUT_VERSION}"));
        }
    }
}
