//! The committed DBC (`configs/can/amb-hil.dbc`) read by Python cantools gives names,
//! comments and cycle times, not bare numbers: a ControllerStatus frame encoded here
//! decodes to its state's name, an OperatorAck to its result's and refusal reason's
//! names, in both frame shapes; every message and signal has a comment and the
//! periodic messages their cycle time at the 10 kHz reference loop.
//!
//! cantools is required (pip install cantools; scripts/test-all.sh installs it).

use rig_io::bus_health::{BusHealth, BusState, ChannelsHealth};
use rig_io::codec::{Encoder, Frames};
use rig_io::convert;
use rig_io::message::{OperatorAckMsg, StatusMsg};
use rig_io::{Message, Shape};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `id hex-data` per frame of `m` in `shape`.
fn frames(m: &Message, shape: Shape) -> Vec<String> {
    let mut enc = Encoder::new(shape);
    let mut fr = Frames::new();
    enc.encode(m, &mut fr);
    fr.iter()
        .map(|f| {
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            format!("{} {hex}", f.id)
        })
        .collect()
}

const PEER: &str = r#"
import sys, cantools
db = cantools.database.load_file(sys.argv[1])
out = []
for line in sys.stdin.read().split("\n"):
    if not line.strip():
        continue
    fid, hexdata = line.split()
    msg = db.get_message_by_frame_id(int(fid))
    sig = msg.decode(bytes.fromhex(hexdata), decode_choices=True)
    for k in ("State", "Result", "Reason", "Command", "State0", "State1"):
        if k in sig:
            out.append(f"{msg.name}.{k}={sig[k]}")
missing = []
for msg in db.messages:
    if not msg.comment:
        missing.append(msg.name)
    for s in msg.signals:
        if not s.comment:
            missing.append(msg.name + "." + s.name)
out.append("missing comments: " + ",".join(missing))
for name in ("SensorSample", "AmpCommand", "AmpStatus", "ControllerStatus", "ControllerBusHealth", "Alarm"):
    out.append(f"cycle {name} {db.get_message_by_name(name).cycle_time}")
print("\n".join(out))
"#;

fn decode(lines: &[String]) -> String {
    let dbc = root().join("configs/can/amb-hil.dbc");
    let mut child = Command::new("python3")
        .arg("-c")
        .arg(PEER)
        .arg(&dbc)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 (with cantools: pip install cantools)");
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().expect("stdin");
        stdin
            .write_all(lines.join("\n").as_bytes())
            .expect("write frames");
    }
    let o = child.wait_with_output().expect("python3");
    assert!(
        o.status.success(),
        "cantools failed (pip install cantools): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn cantools_decodes_states_and_refusal_reasons_to_their_names() {
    let spinning = convert::state_code(amb_controller::State::Spinning);
    let status = Message::Status(StatusMsg {
        state: spinning,
        armed: true,
        drive_enabled: true,
        speed_rad_s: 523.6,
        cycle: 1234,
        ..StatusMsg::default()
    });
    let ack = Message::OperatorAck(OperatorAckMsg {
        dest_node: 16,
        sequence: 3,
        command: convert::OP_LEVITATE,
        result: convert::RESULT_REFUSED,
        reason: 1,
        state: convert::state_code(amb_controller::State::Landed),
        value_a: 0.0,
        value_b: 0.0,
    });
    // Two channels: the rig's warning, the controller's bus-off.
    let health = ChannelsHealth::of(&[
        BusHealth {
            state: BusState::Warning,
            tx_errors: 100,
            ..BusHealth::default()
        },
        BusHealth {
            state: BusState::BusOff,
            tx_errors: 255,
            ..BusHealth::default()
        },
    ]);
    let bus = Message::BusHealth(convert::bus_health_msg(&health, true));
    let mut lines = Vec::new();
    for shape in [Shape::Fd, Shape::Classic] {
        lines.extend(frames(&status, shape));
        lines.extend(frames(&ack, shape));
        lines.extend(frames(&bus, shape));
    }
    let out = decode(&lines);
    // FD and the classic part that carries the signal: the same names.
    for want in [
        "ControllerStatus.State=spinning",
        "ControllerStatus_P0.State=spinning",
        "OperatorAck.Result=refused",
        "OperatorAck.Reason=not-armed",
        "OperatorAck.State=landed",
        "OperatorAck.Command=levitate",
        "OperatorAck_P0.Reason=not-armed",
        "ControllerBusHealth.State0=warning",
        "ControllerBusHealth.State1=bus-off",
        "ControllerBusHealth_P0.State0=warning",
        "ControllerBusHealth_P2.State1=bus-off",
    ] {
        assert!(out.lines().any(|l| l == want), "no `{want}` in:\n{out}");
    }
    // The names are the code's display names (the console's, the records').
    assert_eq!(convert::state_name(spinning), "spinning");
    for s in [BusState::Warning, BusState::BusOff] {
        assert_eq!(convert::bus_state_name(s.code()), s.name());
    }
    assert!(
        out.contains("missing comments: \n") || out.contains("missing comments: \r\n"),
        "signals without a comment:\n{out}"
    );
    // Cycle times at 10 kHz with the default profile (AmpStatus every 5 cycles, the
    // heartbeat at 200 Hz); the alarm is an event message.
    for want in [
        "cycle SensorSample 0.1",
        "cycle AmpCommand 0.1",
        "cycle AmpStatus 0.5",
        "cycle ControllerStatus 5",
        "cycle ControllerBusHealth 5",
        "cycle Alarm None",
    ] {
        assert!(
            out.lines().any(|l| l == want || l == format!("{want}.0")),
            "no `{want}` in:\n{out}"
        );
    }
}
