//! docs/driver.md must say what the code does: every message table (offsets,
//! types, sizes, the layout version, the `reserved` rule), every service
//! setting, the type names it quotes (here and in the README) and the
//! refusals it describes are checked here against the Rust definitions.

use core::mem::{align_of, offset_of, size_of};

use crate::ipc::services::{
    event_settings, joint_state_settings, telemetry_settings, torque_settings, PubSubSettings,
};
use crate::ipc::{
    status, ControlRequest, ControlResponse, JointState, Message, Telemetry, TorqueCommand,
    LAYOUT_VERSION, MAX_JOINTS, MAX_TASK_DIMENSION,
};

const DOC: &str = include_str!("../../../docs/driver.md");
const README: &str = include_str!("../../../README.md");

/// One documented field: offset, name, type, meaning.
#[derive(Debug, PartialEq, Eq)]
struct Row {
    offset: usize,
    field: String,
    ty: String,
    meaning: String,
}

fn cells(line: &str) -> Vec<String> {
    line.trim()
        .trim_matches('|')
        .split('|')
        .map(|c| c.trim().trim_matches('`').to_owned())
        .collect()
}

/// The rows of the table under the heading that starts with `### {type}`,
/// and the size and alignment the heading states.
fn message_table(type_name: &str) -> (Vec<Row>, usize, usize) {
    let mut lines = DOC.lines();
    let heading = lines
        .by_ref()
        .find(|l| l.starts_with("### ") && l.contains(&format!("`{type_name}`")))
        .unwrap_or_else(|| panic!("docs/driver.md has no section for {type_name}"));
    let number_before = |word: &str| -> usize {
        let at = heading
            .find(word)
            .unwrap_or_else(|| panic!("{heading}: no {word}"));
        let digits: String = heading[..at]
            .trim_end()
            .chars()
            .rev()
            .take_while(|c| c.is_ascii_digit())
            .collect();
        digits.chars().rev().collect::<String>().parse().unwrap()
    };
    let size = number_before(" bytes");
    let align_at = heading.find("alignment ").expect("alignment in heading");
    let align: usize = heading[align_at + "alignment ".len()..]
        .trim()
        .parse()
        .unwrap();
    let rows = lines
        .skip_while(|l| !l.starts_with("| offset"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let c = cells(l);
            Row {
                offset: c[0].parse().unwrap_or_else(|_| panic!("bad offset in {l}")),
                field: c[1].clone(),
                ty: c[2].clone(),
                meaning: c[4].clone(),
            }
        })
        .collect();
    (rows, size, align)
}

fn type_size(ty: &str) -> usize {
    match ty {
        "u32" => 4,
        "u64" | "i64" | "f64" => 8,
        "f64[3]" => 24,
        "f64[8]" => 64,
        "u8[32]" => 32,
        "u8[64]" => 64,
        "u8[128]" => 128,
        "u8[4096]" => 4096,
        other => panic!("undocumented wire type {other}"),
    }
}

/// Checks one documented table against the real layout.
fn check(type_name: &str, size: usize, align: usize, fields: &[(&str, usize, usize)]) {
    let (rows, doc_size, doc_align) = message_table(type_name);
    assert_eq!(doc_size, size, "{type_name}: size");
    assert_eq!(doc_align, align, "{type_name}: alignment");
    let documented: Vec<&str> = rows.iter().map(|r| r.field.as_str()).collect();
    let real: Vec<&str> = fields.iter().map(|f| f.0).collect();
    assert_eq!(documented, real, "{type_name}: fields and their order");
    let mut end = 0;
    for (row, &(name, offset, field_size)) in rows.iter().zip(fields) {
        assert_eq!(row.offset, offset, "{type_name}.{name}: offset");
        assert_eq!(
            type_size(&row.ty),
            field_size,
            "{type_name}.{name}: type {}",
            row.ty
        );
        assert_eq!(row.offset, end, "{type_name}.{name}: padding before it");
        match name {
            "layout_version" => assert_eq!(
                row.meaning,
                LAYOUT_VERSION.to_string(),
                "{type_name}.layout_version"
            ),
            "reserved" => assert_eq!(
                row.meaning, "0; receivers ignore it",
                "{type_name}.reserved"
            ),
            _ => {}
        }
        end = offset + field_size;
    }
    assert_eq!(end, size, "{type_name}: padding at the end");
}

macro_rules! fields {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let v: Vec<(&str, usize, usize)> = vec![$((
            stringify!($f),
            offset_of!($t, $f),
            {
                fn size_of_field<F>(_: fn(&$t) -> &F) -> usize { size_of::<F>() }
                size_of_field(|m: &$t| &m.$f)
            },
        )),*];
        v
    }};
}

#[test]
fn the_joint_state_table_matches_the_struct() {
    check(
        JointState::TYPE_NAME,
        size_of::<JointState>(),
        align_of::<JointState>(),
        &fields!(JointState {
            layout_version,
            status_flags,
            sequence,
            plant_time_ns,
            publish_time_ns,
            joint_count,
            reserved,
            q_rad,
            qd_rad_s
        }),
    );
}

#[test]
fn the_torque_command_table_matches_the_struct() {
    check(
        TorqueCommand::TYPE_NAME,
        size_of::<TorqueCommand>(),
        align_of::<TorqueCommand>(),
        &fields!(TorqueCommand {
            layout_version,
            mode_flags,
            sequence,
            state_sequence,
            state_publish_time_ns,
            publish_time_ns,
            joint_count,
            reserved,
            tau_nm
        }),
    );
}

#[test]
fn the_telemetry_table_matches_the_struct() {
    check(
        Telemetry::TYPE_NAME,
        size_of::<Telemetry>(),
        align_of::<Telemetry>(),
        &fields!(Telemetry {
            layout_version,
            fault_flags,
            sequence,
            state_sequence,
            time_s,
            joint_count,
            task_dimension,
            desired_tip_m,
            actual_tip_m,
            error_m,
            task_error,
            q_rad,
            qd_rad_s,
            tau_nm,
            kv_per_s,
            kp_per_s2,
            qp_iterations,
            qp_status,
            active_bounds,
            fallback,
            compute_ns,
            wakeup_lateness_ns,
            overruns,
            stale_states,
            cycles,
            publish_time_ns
        }),
    );
}

/// The value in the row `| name | ...` of the first table that has one.
fn setting_row(name: &str) -> Vec<String> {
    let key = format!("| `{name}` |");
    let line = DOC
        .lines()
        .find(|l| l.starts_with(&key))
        .unwrap_or_else(|| panic!("docs/driver.md has no setting {name}"));
    cells(line)[1..].to_vec()
}

#[test]
fn the_service_settings_tables_match_the_code() {
    let services: [PubSubSettings; 3] = [
        joint_state_settings(),
        torque_settings(),
        telemetry_settings(),
    ];
    let column =
        |f: fn(&PubSubSettings) -> String| -> Vec<String> { services.iter().map(f).collect() };
    assert_eq!(
        setting_row("max_publishers"),
        column(|s| s.max_publishers.to_string())
    );
    assert_eq!(
        setting_row("max_subscribers"),
        column(|s| s.max_subscribers.to_string())
    );
    assert_eq!(
        setting_row("max_nodes")[..3],
        column(|s| s.max_nodes.to_string())[..]
    );
    assert_eq!(
        setting_row("subscriber_max_buffer_size"),
        column(|s| s.subscriber_max_buffer_size.to_string())
    );
    assert_eq!(
        setting_row("subscriber_max_borrowed_samples"),
        column(|s| s.subscriber_max_borrowed_samples.to_string())
    );
    assert_eq!(
        setting_row("history_size"),
        column(|s| s.history_size.to_string())
    );
    assert_eq!(
        setting_row("enable_safe_overflow"),
        column(|s| s.enable_safe_overflow.to_string())
    );
    let e = event_settings();
    assert_eq!(setting_row("max_notifiers"), [e.max_notifiers.to_string()]);
    assert_eq!(setting_row("max_listeners"), [e.max_listeners.to_string()]);
    assert_eq!(
        setting_row("event_id_max_value"),
        [e.event_id_max_value.to_string()]
    );
    // `max_nodes` appears in both tables; the event table's row comes second.
    let event_nodes = DOC
        .lines()
        .filter(|l| l.starts_with("| `max_nodes` |"))
        .nth(1)
        .map(cells)
        .expect("max_nodes in the event table");
    assert_eq!(event_nodes[1..], [e.max_nodes.to_string()]);
    assert!(DOC.contains("`layout_version` | u32 | – | 2 |"));
    assert_eq!(LAYOUT_VERSION, 2);
    assert!(DOC.contains(&format!("`MAX_JOINTS` = {MAX_JOINTS}")));
    assert!(DOC.contains(&format!("`MAX_TASK_DIMENSION` = {MAX_TASK_DIMENSION}")));
}

#[test]
fn the_control_message_tables_match_the_structs() {
    check(
        ControlRequest::TYPE_NAME,
        size_of::<ControlRequest>(),
        align_of::<ControlRequest>(),
        &fields!(ControlRequest {
            layout_version,
            kind,
            sequence,
            send_time_ns,
            robot,
            key,
            value
        }),
    );
    check(
        ControlResponse::TYPE_NAME,
        size_of::<ControlResponse>(),
        align_of::<ControlResponse>(),
        &fields!(ControlResponse {
            layout_version,
            outcome,
            request_sequence,
            lifecycle,
            clock,
            fault_flags,
            plant_status_flags,
            server_pid,
            text_len,
            cycles,
            overruns,
            stale_states,
            state_faults,
            safe_commands,
            changes,
            effective_after_state,
            last_state_sequence,
            last_state_age_ns,
            rate_hz,
            publish_time_ns,
            law,
            text
        }),
    );
}

#[test]
fn the_control_service_settings_and_request_kinds_match_the_code() {
    let c = crate::ipc::services::control_settings();
    let section: Vec<&str> = DOC
        .lines()
        .skip_while(|l| !l.starts_with("| control setting |"))
        .take_while(|l| l.starts_with('|'))
        .collect();
    let row = |name: &str| -> String {
        let line = section
            .iter()
            .find(|l| l.starts_with(&format!("| `{name}` |")))
            .unwrap_or_else(|| panic!("docs/driver.md: no control setting {name}"));
        cells(line)[1].clone()
    };
    assert_eq!(section.len(), 12, "header, rule and ten settings");
    assert_eq!(row("max_servers"), c.max_servers.to_string());
    assert_eq!(row("max_clients"), c.max_clients.to_string());
    assert_eq!(row("max_nodes"), c.max_nodes.to_string());
    assert_eq!(
        row("max_active_requests_per_client"),
        c.max_active_requests_per_client.to_string()
    );
    assert_eq!(
        row("max_loaned_requests"),
        c.max_loaned_requests.to_string()
    );
    assert_eq!(
        row("max_response_buffer_size"),
        c.max_response_buffer_size.to_string()
    );
    assert_eq!(
        row("max_borrowed_responses_per_pending_response"),
        c.max_borrowed_responses_per_pending_response.to_string()
    );
    assert_eq!(
        row("enable_safe_overflow_for_requests"),
        c.enable_safe_overflow_for_requests.to_string()
    );
    assert_eq!(
        row("enable_safe_overflow_for_responses"),
        c.enable_safe_overflow_for_responses.to_string()
    );
    assert_eq!(
        row("enable_fire_and_forget_requests"),
        c.enable_fire_and_forget_requests.to_string()
    );
    use crate::ipc::{lifecycle, outcome, request};
    for (name, code) in [
        ("STATUS", request::STATUS),
        ("ACTIVATE", request::ACTIVATE),
        ("DEACTIVATE", request::DEACTIVATE),
        ("STOP", request::STOP),
        ("PARAM_GET", request::PARAM_GET),
        ("PARAM_SET", request::PARAM_SET),
        ("PARAM_DUMP", request::PARAM_DUMP),
        ("SWITCH", request::SWITCH),
    ] {
        let row = format!("| {code} | `{name}` |");
        assert!(DOC.contains(&row), "docs/driver.md lacks the row {row:?}");
    }
    assert!(DOC.contains(&format!(
        "{} done, {} refused (nothing changed; `text` says why), {} unsupported layout version",
        outcome::DONE,
        outcome::REFUSED,
        outcome::UNSUPPORTED_LAYOUT
    )));
    assert!(DOC.contains(&format!(
        "with `outcome` **{}** (unsupported layout version)",
        outcome::UNSUPPORTED_LAYOUT
    )));
    let old = ControlRequest {
        layout_version: 1,
        ..ControlRequest::new(request::STATUS, 0, "scara", "", "")
    };
    let refusal = crate::ipc::services::unsupported_layout(&old.check_layout().unwrap_err());
    assert_eq!(refusal.layout_version, LAYOUT_VERSION);
    assert_eq!(refusal.outcome, outcome::UNSUPPORTED_LAYOUT);
    let text = crate::ipc::messages::read_text(&refusal.text).unwrap();
    assert!(
        DOC.contains(&format!("`{text}`")),
        "docs/driver.md lacks {text:?}"
    );
    assert!(DOC.contains(&format!(
        "{} active, {} inactive, {} stopped",
        lifecycle::ACTIVE,
        lifecycle::INACTIVE,
        lifecycle::STOPPED
    )));
}

#[test]
fn the_status_flag_table_matches_the_bits() {
    for (name, bit) in [
        ("FAULT_WATCHDOG", status::FAULT_WATCHDOG),
        ("FAULT_SENSOR", status::FAULT_SENSOR),
        ("SATURATED_COMMAND", status::SATURATED_COMMAND),
        ("LOCKSTEP", status::LOCKSTEP),
        ("STALE_COMMAND", status::STALE_COMMAND),
        ("JOINT_LIMIT", status::JOINT_LIMIT),
        ("HELD", status::HELD),
    ] {
        let row = format!("| {} | 0x{bit:02x} | `{name}` |", bit.trailing_zeros());
        assert!(DOC.contains(&row), "docs/driver.md lacks the row {row:?}");
    }
}

#[test]
fn the_telemetry_fault_flag_table_matches_the_bits() {
    use crate::ipc::fault;
    for (name, bit) in [
        ("STALE_STATE", fault::STALE_STATE),
        ("OVERRUN", fault::OVERRUN),
        ("QP_FAILED", fault::QP_FAILED),
        ("PLANT_FAULT", fault::PLANT_FAULT),
        ("NO_STATE", fault::NO_STATE),
        ("SAFE_STOP", fault::SAFE_STOP),
        ("BAD_STATE", fault::BAD_STATE),
        ("OUT_OF_SEQUENCE", fault::OUT_OF_SEQUENCE),
        ("LATCHED", fault::LATCHED),
        ("INACTIVE", fault::INACTIVE),
        ("OPERATOR_STOP", fault::OPERATOR_STOP),
        ("RECONFIGURED", fault::RECONFIGURED),
    ] {
        let width = if bit > 0xff { 3 } else { 2 };
        let row = format!("| {} | 0x{bit:0width$x} | `{name}` |", bit.trailing_zeros());
        assert!(DOC.contains(&row), "docs/driver.md lacks the row {row:?}");
    }
}

#[test]
fn the_mode_flag_table_matches_the_bits() {
    use crate::ipc::mode;
    for (name, bit) in [
        ("ACTIVE", mode::ACTIVE),
        ("SAFE_STOP", mode::SAFE_STOP),
        ("FAULT", mode::FAULT),
        ("SATURATED", mode::SATURATED),
        ("FALLBACK", mode::FALLBACK),
        ("INACTIVE", mode::INACTIVE),
        ("OPERATOR_STOP", mode::OPERATOR_STOP),
    ] {
        let row = format!("| {} | 0x{bit:02x} | `{name}` |", bit.trailing_zeros());
        assert!(DOC.contains(&row), "docs/driver.md lacks the row {row:?}");
    }
}

/// The keys of the table under `### {heading}` (first column, in backticks).
fn table_keys(heading: &str) -> Vec<String> {
    let start = DOC
        .find(&format!("### {heading}"))
        .unwrap_or_else(|| panic!("docs/driver.md has no section {heading:?}"));
    DOC[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| cells(l)[0].trim_matches('`').to_string())
        .collect()
}

#[test]
fn the_plant_report_table_lists_exactly_the_report_keys() {
    let report = serde_json::to_value(crate::PlantReport::default()).expect("json");
    let mut keys: Vec<String> = report
        .as_object()
        .expect("an object")
        .keys()
        .cloned()
        .collect();
    let mut documented = table_keys("The plant's report");
    keys.sort();
    documented.sort();
    assert_eq!(documented, keys, "docs/driver.md's plant report table");
    let percentiles = serde_json::to_value(crate::rt::Percentiles::default()).expect("json");
    for key in percentiles.as_object().expect("an object").keys() {
        assert!(
            DOC.contains(&format!("`{key}`")),
            "the percentiles key {key} is not documented"
        );
    }
}

/// The refusal the document describes is the one the code makes: a
/// message for another joint count, or with a non-zero unused entry.
#[test]
fn the_documented_joint_count_refusal_is_the_codes() {
    let s = JointState::new(0, 0, [0.0; 2], [0.0; 2]);
    assert!(s.check(Some(2)).is_ok());
    let err = s.check(Some(7)).unwrap_err().to_string();
    assert!(
        DOC.contains(&format!("`{err}`")),
        "docs/driver.md lacks {err:?}"
    );
    let mut c = TorqueCommand::default();
    c.tau_nm[2] = 1.0;
    let err = c.check(Some(2)).unwrap_err().to_string();
    assert!(
        DOC.contains(&format!("`{err}`")),
        "docs/driver.md lacks {err:?}"
    );
}

/// Every message type name the document or the README quotes (the bridge's
/// attachments included) is this layout's: `..._v{LAYOUT_VERSION}`.
#[test]
fn every_quoted_type_name_carries_this_layout_version() {
    let names = [
        JointState::TYPE_NAME,
        TorqueCommand::TYPE_NAME,
        Telemetry::TYPE_NAME,
        ControlRequest::TYPE_NAME,
        ControlResponse::TYPE_NAME,
    ];
    for (file, text) in [("docs/driver.md", DOC), ("README.md", README)] {
        for name in names {
            let stem = name
                .trim_start_matches("pointwise_")
                .rsplit_once("_v")
                .expect("versioned")
                .0;
            let quoted = format!("{stem}_v");
            for (at, _) in text.match_indices(&quoted) {
                let digits: String = text[at + quoted.len()..]
                    .chars()
                    .take_while(char::is_ascii_digit)
                    .collect();
                // A test's deliberately foreign name (`_v999`) is quoted as such.
                if digits == "999" {
                    continue;
                }
                assert_eq!(
                    digits,
                    LAYOUT_VERSION.to_string(),
                    "{file} quotes {stem}_v{digits}"
                );
            }
        }
    }
}

/// `joint_count` 0 is refused by every receiver, an observer without an arm
/// too, with the message the document quotes; `reserved` is ignored.
#[test]
fn joint_count_zero_is_refused_and_reserved_is_ignored_as_documented() {
    let mut empty = JointState::new(0, 0, [0.0; 2], [0.0; 2]);
    empty.joint_count = 0;
    for joints in [None, Some(2)] {
        assert!(empty.check(joints).is_err(), "{joints:?}");
    }
    let err = empty.check(None).unwrap_err().to_string();
    assert!(
        DOC.contains(&format!("`{err}`")),
        "docs/driver.md lacks {err:?}"
    );
    let t = Telemetry {
        joint_count: 0,
        ..Telemetry::default()
    };
    assert!(t.check(None).is_err());
    let mut s = JointState::new(0, 0, [0.5; 2], [0.0; 2]);
    s.reserved = u32::MAX;
    assert_eq!(s.check(Some(2)), Ok(()));
    let c = TorqueCommand {
        reserved: 7,
        ..TorqueCommand::default()
    };
    assert_eq!(c.check(None), Ok(()));
}

/// The reports' `refused_messages` rows say that every refusal counts.
#[test]
fn refused_messages_is_documented_as_every_refusal() {
    let rows: Vec<&str> = DOC
        .lines()
        .filter(|l| l.starts_with("| `refused_messages` |"))
        .collect();
    assert_eq!(rows.len(), 2, "the plant's and the controller's report");
    for row in rows {
        assert!(row.contains("whatever the reason"), "{row}");
        assert!(
            row.contains("joint count") || row.contains("`joint_count`"),
            "{row}"
        );
        assert!(row.contains("layout"), "{row}");
    }
}
