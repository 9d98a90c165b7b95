//! Between the RT thread's fixed-size values and the logged protobuf messages, both ways.

use controllers::{Branch, LawKind, States};
use hal::SignalStatus;

use super::proto::{foxglove, google, rig};
use crate::events::{Event, EventKind, Level};
use crate::record::{Record, Timing};
use crate::safety::{FailCause, SafetyEvent};

/// Schema name, channel topic and descriptor set of each logged message.
pub struct Schema {
    /// Full protobuf message name (the MCAP schema name).
    pub name: &'static str,
    /// Channel topic.
    pub topic: &'static str,
    /// Serialised `FileDescriptorSet` with the message's file and its imports.
    pub fds: &'static [u8],
}

/// `/rig/state`.
pub const STATE: Schema =
    Schema { name: "rig.State", topic: "/rig/state", fds: include_bytes!(concat!(env!("OUT_DIR"), "/rig.State.fds")) };
/// `/rig/timing`.
pub const TIMING: Schema = Schema {
    name: "rig.Timing",
    topic: "/rig/timing",
    fds: include_bytes!(concat!(env!("OUT_DIR"), "/rig.Timing.fds")),
};
/// `/rig/events`.
pub const EVENTS: Schema = Schema {
    name: "foxglove.Log",
    topic: "/rig/events",
    fds: include_bytes!(concat!(env!("OUT_DIR"), "/foxglove.Log.fds")),
};
/// `/rig/params`.
pub const PARAMS: Schema = Schema {
    name: "rig.Params",
    topic: "/rig/params",
    fds: include_bytes!(concat!(env!("OUT_DIR"), "/rig.Params.fds")),
};
/// `/rig/experiment`.
pub const EXPERIMENT: Schema = Schema {
    name: "rig.ExperimentStep",
    topic: "/rig/experiment",
    fds: include_bytes!(concat!(env!("OUT_DIR"), "/rig.ExperimentStep.fds")),
};
/// All five, in channel order.
pub const SCHEMAS: [&Schema; 5] = [&STATE, &TIMING, &EVENTS, &PARAMS, &EXPERIMENT];

fn status_to(s: SignalStatus) -> i32 {
    (match s {
        SignalStatus::Fresh => rig::SignalStatus::Fresh,
        SignalStatus::Stale => rig::SignalStatus::Stale,
        SignalStatus::OutOfRange => rig::SignalStatus::OutOfRange,
        SignalStatus::Missing => rig::SignalStatus::Missing,
    }) as i32
}

fn status_from(v: i32) -> Result<SignalStatus, String> {
    Ok(match rig::SignalStatus::try_from(v).map_err(|_| format!("unknown signal status {v}"))? {
        rig::SignalStatus::Fresh => SignalStatus::Fresh,
        rig::SignalStatus::Stale => SignalStatus::Stale,
        rig::SignalStatus::OutOfRange => SignalStatus::OutOfRange,
        rig::SignalStatus::Missing => SignalStatus::Missing,
    })
}

fn branch_to(b: Branch) -> i32 {
    (match b {
        Branch::Constant => rig::Branch::Constant,
        Branch::Max => rig::Branch::Max,
        Branch::High => rig::Branch::High,
        Branch::Low => rig::Branch::Low,
        Branch::VeryLow => rig::Branch::VeryLow,
        Branch::Fuzzy => rig::Branch::Fuzzy,
    }) as i32
}

fn branch_from(v: i32) -> Result<Branch, String> {
    Ok(match rig::Branch::try_from(v).map_err(|_| format!("unknown branch {v}"))? {
        rig::Branch::Constant => Branch::Constant,
        rig::Branch::Max => Branch::Max,
        rig::Branch::High => Branch::High,
        rig::Branch::Low => Branch::Low,
        rig::Branch::VeryLow => Branch::VeryLow,
        rig::Branch::Fuzzy => Branch::Fuzzy,
    })
}

fn cause_to(c: Option<FailCause>) -> i32 {
    (match c {
        None => rig::FailCause::None,
        Some(FailCause::BadSample) => rig::FailCause::BadSample,
        Some(FailCause::EstimatorSettling) => rig::FailCause::EstimatorSettling,
        Some(FailCause::HalError) => rig::FailCause::HalError,
        Some(FailCause::Overrun) => rig::FailCause::Overrun,
        Some(FailCause::Operator) => rig::FailCause::Operator,
        Some(FailCause::BadDemand) => rig::FailCause::BadDemand,
        Some(FailCause::Implausible) => rig::FailCause::Implausible,
    }) as i32
}

fn cause_from(v: i32) -> Result<Option<FailCause>, String> {
    Ok(match rig::FailCause::try_from(v).map_err(|_| format!("unknown fail-safe cause {v}"))? {
        rig::FailCause::None => None,
        rig::FailCause::BadSample => Some(FailCause::BadSample),
        rig::FailCause::EstimatorSettling => Some(FailCause::EstimatorSettling),
        rig::FailCause::HalError => Some(FailCause::HalError),
        rig::FailCause::Overrun => Some(FailCause::Overrun),
        rig::FailCause::Operator => Some(FailCause::Operator),
        rig::FailCause::BadDemand => Some(FailCause::BadDemand),
        rig::FailCause::Implausible => Some(FailCause::Implausible),
    })
}

fn sign_from(v: i32, what: &str) -> Result<i8, String> {
    i8::try_from(v).map_err(|_| format!("{what} = {v} is not a sign"))
}

/// `/rig/state` message of a record.
pub fn state(r: &Record) -> rig::State {
    let s = &r.states;
    rig::State {
        cycle: r.cycle,
        t_ns: r.t_ns,
        a_base: r.a_base,
        a_mass: r.a_mass,
        x_rel: r.x_rel,
        force: r.force,
        a_base_status: status_to(r.status[0]),
        a_mass_status: status_to(r.status[1]),
        x_rel_status: status_to(r.status[2]),
        force_status: status_to(r.status[3]),
        // Both absent when Missing: a 1-DOF log's messages stay as they were.
        a_unsprung: if r.a_unsprung_status == SignalStatus::Missing { 0.0 } else { r.a_unsprung },
        a_unsprung_status: (r.a_unsprung_status != SignalStatus::Missing).then(|| status_to(r.a_unsprung_status)),
        states: Some(rig::EstimatedStates {
            t_ns: s.t_ns,
            x_rel: s.x_rel,
            v_rel: s.v_rel,
            v_mass: s.v_mass,
            v_base: s.v_base,
            a_mass: s.a_mass,
            sx: s.sx.into(),
            sv: s.sv.into(),
            s_vmass: s.s_vmass.into(),
            s_vbase: s.s_vbase.into(),
            valid: s.valid,
        }),
        law_id: r.law_id.into(),
        branch: branch_to(r.branch),
        fraction: r.fraction,
        requested_a: r.requested_a,
        current_a: r.current_a,
        fail_safe: cause_to(r.fail_safe),
        read_failed: r.read_failed,
        external_fault: cause_to(r.external_fault),
        write_failed: r.write_failed,
        frame_counter: r.frame_counter,
        sync_latency_ns: r.sync_latency_ns,
    }
}

/// The record back from its `/rig/state` message.
pub fn record(m: &rig::State) -> Result<Record, String> {
    let s = m.states.unwrap_or_default();
    Ok(Record {
        cycle: m.cycle,
        t_ns: m.t_ns,
        a_base: m.a_base,
        a_mass: m.a_mass,
        x_rel: m.x_rel,
        force: m.force,
        status: [
            status_from(m.a_base_status)?,
            status_from(m.a_mass_status)?,
            status_from(m.x_rel_status)?,
            status_from(m.force_status)?,
        ],
        a_unsprung: if m.a_unsprung_status.is_some() { m.a_unsprung } else { f64::NAN },
        a_unsprung_status: m.a_unsprung_status.map_or(Ok(SignalStatus::Missing), status_from)?,
        states: States {
            t_ns: s.t_ns,
            x_rel: s.x_rel,
            v_rel: s.v_rel,
            v_mass: s.v_mass,
            v_base: s.v_base,
            a_mass: s.a_mass,
            sx: sign_from(s.sx, "sx")?,
            sv: sign_from(s.sv, "sv")?,
            s_vmass: sign_from(s.s_vmass, "s_vmass")?,
            s_vbase: sign_from(s.s_vbase, "s_vbase")?,
            valid: s.valid,
        },
        law_id: u8::try_from(m.law_id).map_err(|_| format!("law_id {} out of range", m.law_id))?,
        branch: branch_from(m.branch)?,
        fraction: m.fraction,
        requested_a: m.requested_a,
        current_a: m.current_a,
        fail_safe: cause_from(m.fail_safe)?,
        read_failed: m.read_failed,
        external_fault: cause_from(m.external_fault)?,
        write_failed: m.write_failed,
        frame_counter: m.frame_counter,
        sync_latency_ns: m.sync_latency_ns,
    })
}

/// `/rig/timing` message.
pub fn timing(t: &Timing) -> rig::Timing {
    rig::Timing {
        cycle: t.cycle,
        deadline_ns: t.deadline_ns,
        woke_ns: t.woke_ns,
        end_ns: t.end_ns,
        overruns: t.overruns,
        missed: t.missed,
        latency_ns: t.latency_ns(),
        exec_ns: t.exec_ns(),
    }
}

/// The timing back from its message.
pub fn timing_from(m: &rig::Timing) -> Timing {
    Timing {
        cycle: m.cycle,
        deadline_ns: m.deadline_ns,
        woke_ns: m.woke_ns,
        end_ns: m.end_ns,
        overruns: m.overruns,
        missed: m.missed,
    }
}

/// `/rig/params` message.
pub fn params(cycle: u64, t_ns: u64, law: &LawKind) -> rig::Params {
    let mut p = rig::Params { cycle, t_ns, law: law.name().into(), law_id: law.id().into(), ..Default::default() };
    match *law {
        LawKind::Passive { fraction } => p.fraction = Some(fraction),
        LawKind::RakhejaSankar { beta } | LawKind::Skyhook { beta } | LawKind::Groundhook { beta } => {
            p.beta = Some(beta)
        }
        LawKind::Nrs { beta, gamma } => {
            p.beta = Some(beta);
            p.gamma = Some(gamma);
        }
        LawKind::Lrd { delta_m, beta } => {
            p.delta_m = Some(delta_m);
            p.beta = Some(beta);
        }
        // A struct of plain numbers and flags: serialising it cannot fail.
        LawKind::Fuzzy(c) => p.fuzzy_json = serde_json::to_string(&c).ok(),
    }
    p
}

/// The law back from its `/rig/params` message.
pub fn law_from(p: &rig::Params) -> Result<LawKind, String> {
    let need = |v: Option<f64>, what: &str| v.ok_or_else(|| format!("law {} without {what}", p.law));
    Ok(match p.law.as_str() {
        "passive" => LawKind::Passive { fraction: need(p.fraction, "fraction")? },
        "rakheja-sankar" => LawKind::RakhejaSankar { beta: need(p.beta, "beta")? },
        "nrs" => LawKind::Nrs { beta: need(p.beta, "beta")?, gamma: need(p.gamma, "gamma")? },
        "skyhook" => LawKind::Skyhook { beta: need(p.beta, "beta")? },
        "groundhook" => LawKind::Groundhook { beta: need(p.beta, "beta")? },
        "lrd" => LawKind::Lrd { delta_m: need(p.delta_m, "delta_m")?, beta: need(p.beta, "beta")? },
        "fuzzy" => {
            let json = p.fuzzy_json.as_deref().ok_or("law fuzzy without its fuzzy_json configuration")?;
            LawKind::Fuzzy(
                serde_json::from_str(json).map_err(|e| format!("law fuzzy: fuzzy_json does not parse: {e}"))?,
            )
        }
        other => return Err(format!("unknown law {other:?}")),
    })
}

/// A law and its parameters as text: `nrs beta=0 gamma=0.7`.
pub fn law_text(law: &LawKind) -> String {
    match *law {
        LawKind::Passive { fraction } => format!("passive fraction={fraction}"),
        LawKind::RakhejaSankar { beta } => format!("rakheja-sankar beta={beta}"),
        LawKind::Nrs { beta, gamma } => format!("nrs beta={beta} gamma={gamma}"),
        LawKind::Skyhook { beta } => format!("skyhook beta={beta}"),
        LawKind::Groundhook { beta } => format!("groundhook beta={beta}"),
        LawKind::Lrd { delta_m, beta } => format!("lrd delta_m={delta_m} beta={beta}"),
        LawKind::Fuzzy(c) => format!("fuzzy c_min_nspm={} c_max_nspm={}", c.c_min_nspm, c.c_max_nspm),
    }
}

/// The human text of an event, e.g. `fail-safe: bad-sample`.
pub fn event_text(kind: &EventKind) -> String {
    match kind {
        EventKind::Started { realtime: true } => "started with real-time scheduling".into(),
        EventKind::Started { realtime: false } => "started without real-time scheduling (best effort)".into(),
        EventKind::Safety(SafetyEvent::Enter(c)) => format!("fail-safe: {}", c.name()),
        EventKind::Safety(SafetyEvent::Leave) => "fail-safe left: the law drives the damper".into(),
        EventKind::Safety(SafetyEvent::Clamped) => "current clamped to [0, I_max]".into(),
        EventKind::Hal(e) => format!("hal error: {e}"),
        EventKind::HalRecovered { failed_cycles, errors, suppressed } => format!(
            "hal errors ended: {failed_cycles} cycles failed, {errors} errors ({suppressed} identical repeats not logged; \
             each record's read_failed / write_failed has them all)"
        ),
        EventKind::HalReopened { device, attempts, gone_ms } => format!(
            "hal reopened: {device} came back after {gone_ms} ms gone; a new socket is bound to it by name \
             ({attempts} attempts)"
        ),
        EventKind::Overrun { missed, exec_ns } => format!(
            "overrun: {missed} deadline{} missed (exec {} us)",
            if *missed == 1 { "" } else { "s" },
            exec_ns / 1000
        ),
        EventKind::OverrunFailSafe { consecutive } => {
            format!("overrun policy: fail-safe after {consecutive} consecutive overruns")
        }
        EventKind::OverrunStop { total } => format!("overrun policy: stopping after {total} overruns"),
        EventKind::LogDrops { dropped } => format!("dropped {dropped} records (channel full)"),
        EventKind::LawChanged(law) => format!("law changed: {}", law_text(law)),
        EventKind::Fault { index, kind, signal, start: true } => {
            format!("injected fault {index} starts: {kind} on {signal}")
        }
        EventKind::Fault { index, kind, signal, start: false } => {
            format!("injected fault {index} ends: {kind} on {signal}")
        }
        EventKind::Operator { uid, op, accepted: true } => format!("operator uid {uid}: {op} accepted"),
        EventKind::Operator { uid, op, accepted: false } => format!("operator uid {uid}: {op} refused"),
        EventKind::HalErrorStop { consecutive } => {
            format!("hal error policy: stopping after {consecutive} consecutive failed cycles")
        }
        EventKind::Stopping { signal: 0 } => "stopping (end of run)".into(),
        EventKind::Stopping { signal } => format!("stopping (signal {signal})"),
    }
}

/// foxglove.Log level of an event level.
pub fn level_to(l: Level) -> i32 {
    (match l {
        Level::Debug => foxglove::log::Level::Debug,
        Level::Info => foxglove::log::Level::Info,
        Level::Warning => foxglove::log::Level::Warning,
        Level::Error => foxglove::log::Level::Error,
        Level::Fatal => foxglove::log::Level::Fatal,
    }) as i32
}

/// Event level of a foxglove.Log level (UNKNOWN reads as Debug).
pub fn level_from(v: i32) -> Level {
    match foxglove::log::Level::try_from(v) {
        Ok(foxglove::log::Level::Info) => Level::Info,
        Ok(foxglove::log::Level::Warning) => Level::Warning,
        Ok(foxglove::log::Level::Error) => Level::Error,
        Ok(foxglove::log::Level::Fatal) => Level::Fatal,
        _ => Level::Debug,
    }
}

/// A foxglove.Log at `t_ns`.
pub fn log(t_ns: u64, level: Level, message: String) -> foxglove::Log {
    foxglove::Log {
        timestamp: Some(google::protobuf::Timestamp {
            seconds: (t_ns / 1_000_000_000) as i64,
            nanos: (t_ns % 1_000_000_000) as i32,
        }),
        level: level_to(level),
        message,
        name: "rig".into(),
        file: String::new(),
        line: 0,
    }
}

/// The foxglove.Log of an RT event.
pub fn event(e: &Event) -> foxglove::Log {
    log(e.t_ns, e.kind.level(), event_text(&e.kind))
}

/// `/rig/experiment` message.
pub fn experiment(
    cycle: u64,
    t_ns: u64,
    index: u32,
    steps: u32,
    label: String,
    phase: rig::experiment_step::Phase,
) -> rig::ExperimentStep {
    rig::ExperimentStep { cycle, t_ns, index, steps, label, phase: phase as i32 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texts() {
        assert_eq!(event_text(&EventKind::Safety(SafetyEvent::Enter(FailCause::BadSample))), "fail-safe: bad-sample");
        assert_eq!(
            event_text(&EventKind::Overrun { missed: 3, exec_ns: 812_400 }),
            "overrun: 3 deadlines missed (exec 812 us)"
        );
        assert_eq!(
            event_text(&EventKind::LawChanged(LawKind::Nrs { beta: 0.0, gamma: 0.7 })),
            "law changed: nrs beta=0 gamma=0.7"
        );
        assert_eq!(event_text(&EventKind::LogDrops { dropped: 12 }), "dropped 12 records (channel full)");
    }

    #[test]
    fn laws_round_trip() {
        for law in [
            LawKind::Passive { fraction: 0.5 },
            LawKind::RakhejaSankar { beta: 0.1 },
            LawKind::Nrs { beta: 0.1, gamma: 0.7 },
            LawKind::Skyhook { beta: 0.2 },
            LawKind::Groundhook { beta: 0.3 },
            LawKind::Lrd { delta_m: 1e-3, beta: 0.05 },
            // Numbers without a short decimal form must come back bit for bit.
            LawKind::Fuzzy(controllers::FuzzyConfig {
                c_max_nspm: 8000.0 / 3.0,
                v_rel: controllers::fuzzy::InputSets { core: 0.1f64.sqrt(), support: std::f64::consts::PI },
                ..Default::default()
            }),
        ] {
            assert_eq!(law_from(&params(1, 2, &law)).unwrap(), law);
        }
        let mut p = params(1, 2, &LawKind::from_name("fuzzy").unwrap());
        p.fuzzy_json = None;
        assert!(law_from(&p).unwrap_err().contains("fuzzy_json"));
        p.fuzzy_json = Some("{\"c_max_nspm\": \"big\"}".into());
        assert!(law_from(&p).unwrap_err().contains("does not parse"));
    }

    #[test]
    fn descriptor_sets_hold_the_message_and_its_imports() {
        use prost::Message;
        // A FileDescriptorSet is `repeated FileDescriptorProto file = 1`; FileDescriptorProto has
        // `name = 1`, `package = 2`. Decode just those, with a hand-written prost message.
        #[derive(Clone, PartialEq, prost::Message)]
        struct File {
            #[prost(string, tag = "1")]
            name: String,
            #[prost(string, tag = "2")]
            package: String,
        }
        #[derive(Clone, PartialEq, prost::Message)]
        struct Set {
            #[prost(message, repeated, tag = "1")]
            file: Vec<File>,
        }
        let names = |s: &Schema| Set::decode(s.fds).unwrap().file.into_iter().map(|f| f.name).collect::<Vec<_>>();
        assert_eq!(names(&STATE), ["rig/State.proto"]);
        assert_eq!(names(&EVENTS), ["google/protobuf/timestamp.proto", "foxglove/Log.proto"]);
    }
}
