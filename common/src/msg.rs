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
        4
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
/// `EncoderMsg::flags`: the supervisor commanded a safe stop; the plant
/// passes it on with y(k), and the controlled stop begins at this k.
pub const FLAG_SAFE_STOP: u32 = 1 << 10;
/// `PlantTelemetry::flags`: the controlled stop reached rest, and the stop
/// category of `safety.stop_category` holds (1: braking, 2: holding).
pub const FLAG_STOP_AT_REST: u32 = 1 << 11;
/// `PlantTelemetry::flags`: the plant escalated the controlled stop to
/// braking (category 0), latched: not at rest in time, ...
pub const FLAG_STOP_TIMEOUT: u32 = 1 << 12;
/// ... some |e_i| beyond `safety.stop_max_error`, ...
pub const FLAG_STOP_ERROR: u32 = 1 << 13;
/// ... or some |q̇_i| rising at rest.
pub const FLAG_STOP_RISING: u32 = 1 << 14;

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
    /// Stamped by the sidecar as it publishes, from the latest
    /// `SupervisorMsg`: its `link_rejected`, its `heartbeat_ns` (the
    /// supervisor's clock), and how long ago the robot's bridge forwarded
    /// it (or, on one host, the sidecar took it) \[ns\]. The supervisor
    /// takes the heartbeat's round trip from them.
    pub link_rejected: u64,
    pub heartbeat_echo_ns: u64,
    pub heartbeat_held_ns: u64,
    pub flags: u32,
    pub _pad1: u32,
}

impl PlantTelemetry {
    /// The round trip of sample k: y(k) published to τ(k) taken \[ns\];
    /// None when no τ(k) came in time.
    #[inline]
    pub fn rtt_ns(&self) -> Option<i64> {
        (self.cmd_recv_ns != 0).then(|| self.cmd_recv_ns as i64 - self.publish_ns as i64)
    }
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
    /// The sample at which the supervisor latched its safe stop, −1 for
    /// none. A lockstep plant passes the stop on a fixed number of samples
    /// later (its credit), so that lockstep stops are deterministic.
    pub stop_k: i64,
    pub command: u32,
    /// Joint that triggered a safe stop (or u32::MAX).
    pub joint: u32,
    /// Stamped by the robot's bridge on each message it forwards (0 on one
    /// host): the messages it dropped so far, and when it forwarded this
    /// one (the robot's clock), where the heartbeat's round trip is cut.
    pub link_rejected: u64,
    pub relay_ns: u64,
}

layout!(EncoderMsg, size 88, align 8);
layout!(TorqueMsg, size 72, align 8);
layout!(PlantTelemetry, size 312, align 8);
layout!(ControllerTelemetry, size 296, align 8);
const _: () = assert!(core::mem::size_of::<ControlSignals>() == 9 * 24);
layout!(SupervisorMsg, size 64, align 8);

/// Layout of one field, as `rrr-lab msg-layout --json` and the Python
/// mirror (`clients/python/rrr_msgs.py --layout-json`) print it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldLayout {
    pub name: String,
    pub offset: usize,
    pub size: usize,
    /// `u64`, `i64`, `f64[3]`, `u8[5]`, or a nested message's name.
    pub kind: String,
}

/// Layout of one message: what iceoryx2 matches peers by (type name, size,
/// alignment) and where every field lies, so a foreign mirror can be checked.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MessageLayout {
    pub name: String,
    /// The iceoryx2 type name; None for a message only nested in others.
    pub type_name: Option<String>,
    pub size: usize,
    pub align: usize,
    /// In declaration order.
    pub fields: Vec<FieldLayout>,
}

/// Every message's layout and the flag and command constants.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layouts {
    pub layout_version: u32,
    pub messages: Vec<MessageLayout>,
    /// By name, sorted (a map, so the order of listing does not matter).
    pub constants: std::collections::BTreeMap<String, u32>,
}

/// The `kind` of a field type in [`FieldLayout`].
trait FieldKind {
    fn kind() -> String;
}

macro_rules! scalar_kind {
    ($($t:ty),*) => {$(
        impl FieldKind for $t {
            fn kind() -> String {
                stringify!($t).into()
            }
        }
    )*};
}
scalar_kind!(u8, u32, u64, i64, f64);

impl<T: FieldKind, const N: usize> FieldKind for [T; N] {
    fn kind() -> String {
        format!("{}[{N}]", T::kind())
    }
}

impl FieldKind for ControlSignals {
    fn kind() -> String {
        "ControlSignals".into()
    }
}

/// The accessor only names the field's type `T` (the macro cannot spell it).
fn field_layout<S, T: FieldKind>(name: &str, offset: usize, _: fn(&S) -> &T) -> FieldLayout {
    FieldLayout {
        name: name.into(),
        offset,
        size: core::mem::size_of::<T>(),
        kind: T::kind(),
    }
}

/// A message's layout from its field list. A field missing from the list
/// leaves a hole that `listed_fields_tile_every_message` finds.
macro_rules! describe {
    ($t:ident, $type_name:expr, [$($f:ident),* $(,)?]) => {
        MessageLayout {
            name: stringify!($t).into(),
            type_name: $type_name.map(String::from),
            size: core::mem::size_of::<$t>(),
            align: core::mem::align_of::<$t>(),
            fields: vec![$(field_layout(
                stringify!($f),
                core::mem::offset_of!($t, $f),
                |m: &$t| &m.$f,
            )),*],
        }
    };
}

/// Every message of the trio (and the nested [`ControlSignals`]), with its
/// fields in declaration order.
pub fn layouts() -> Layouts {
    #[rustfmt::skip]
    let messages = vec![
        describe!(EncoderMsg, Some(EncoderMsg::TYPE_NAME), [
            k, tick_ns, publish_ns, y, counts, resolution, flags, _pad,
        ]),
        describe!(TorqueMsg, Some(TorqueMsg::TYPE_NAME), [
            k, recv_ns, send_ns, sample_publish_ns, tau, compute_ns, mode, _pad,
        ]),
        describe!(PlantTelemetry, Some(PlantTelemetry::TYPE_NAME), [
            seq, k, tick_ns, tick_lateness_ns, publish_ns, cmd_recv_ns, ctrl_recv_ns,
            ctrl_send_ns, ctrl_compute_ns, y, q_r, q, qd, tau_cmd, tau_applied, saturated,
            _pad0, deadline_misses, late_commands, dropped_samples, dropped_commands,
            rejected_commands, brake_k, loop_allocations, link_rejected, heartbeat_echo_ns,
            heartbeat_held_ns, flags, _pad1,
        ]),
        describe!(ControlSignals, None::<&str>, [
            e_bar, ed_bar, v_bar, s, s_bound, u_star, tau, reconstruction, q_r,
        ]),
        describe!(ControllerTelemetry, Some(ControllerTelemetry::TYPE_NAME), [
            seq, k, recv_ns, send_ns, wake_latency_ns, compute_ns, signals, safe_stop_k,
            gaps, loop_allocations, mode, flags,
        ]),
        describe!(SupervisorMsg, Some(SupervisorMsg::TYPE_NAME), [
            seq, heartbeat_ns, ack_plant_k, ack_controller_k, stop_k, command, joint,
            link_rejected, relay_ns,
        ]),
    ];
    macro_rules! constants {
        ($($c:ident),* $(,)?) => {
            [$((stringify!($c).to_string(), $c)),*].into_iter().collect()
        };
    }
    let constants = constants!(
        FLAG_END_OF_RUN,
        FLAG_DEADLINE_MISS,
        FLAG_SATURATED,
        FLAG_NO_SUPERVISOR,
        FLAG_MEASURED,
        FLAG_ABORTED,
        FLAG_BRAKING,
        FLAG_SAMPLE_DROPPED,
        FLAG_COMMAND_REJECTED,
        FLAG_COMMAND_DROPPED,
        FLAG_SAFE_STOP,
        FLAG_STOP_AT_REST,
        FLAG_STOP_TIMEOUT,
        FLAG_STOP_ERROR,
        FLAG_STOP_RISING,
        MODE_TRACKING,
        MODE_SAFE_STOP,
        COMMAND_RUN,
        COMMAND_SAFE_STOP,
    );
    Layouts {
        layout_version: LAYOUT_VERSION,
        messages,
        constants,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listed_fields_tile_every_message() {
        let l = layouts();
        assert_eq!(l.messages.len(), 6);
        for m in &l.messages {
            let mut fields = m.fields.clone();
            fields.sort_by_key(|f| f.offset);
            let mut end = 0;
            for f in &fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{}: starts at {}, the fields before end at {end} (a field not listed, or implicit padding)",
                    m.name, f.name, f.offset
                );
                assert!(f.size > 0, "{}.{}: empty", m.name, f.name);
                end = f.offset + f.size;
            }
            assert_eq!(
                end, m.size,
                "{}: the listed fields end at {end}, the struct at {} (a field not listed, or tail padding)",
                m.name, m.size
            );
            assert!(
                m.align.is_power_of_two() && m.size % m.align == 0,
                "{}",
                m.name
            );
        }
    }

    #[test]
    fn layouts_name_kinds_and_type_names() {
        let l = layouts();
        let plant = l
            .messages
            .iter()
            .find(|m| m.name == "PlantTelemetry")
            .unwrap();
        assert_eq!(plant.type_name.as_deref(), Some(PlantTelemetry::TYPE_NAME));
        let kind = |n: &str| {
            plant
                .fields
                .iter()
                .find(|f| f.name == n)
                .unwrap()
                .kind
                .clone()
        };
        assert_eq!(
            [kind("k"), kind("brake_k"), kind("q"), kind("_pad0")],
            ["u64", "i64", "f64[3]", "u8[5]"]
        );
        let ctrl = l
            .messages
            .iter()
            .find(|m| m.name == "ControllerTelemetry")
            .unwrap();
        assert_eq!(ctrl.fields[6].kind, "ControlSignals");
        assert_eq!(ctrl.fields[6].size, 9 * 24);
        assert_eq!(l.constants["FLAG_END_OF_RUN"], FLAG_END_OF_RUN);
        assert_eq!(l.constants.len(), 19);
    }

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
