//! `amb bus check` and the controller's start check, on a host without CAN: an
//! interface that does not exist, and real CAN interfaces described by iproute2 JSON
//! fixtures (tests/fixtures/ip-link, written from ip/iplink_can.c) through a stand-in
//! `ip` (AMB_IP). The same command on vcan runs in the QEMU guest
//! (scripts/vcan-tests.sh, tools/tests/vcan_guest.rs).

use rig_io::load::{self, BusProfile};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rig() -> String {
    root()
        .join("configs/rigs/expander.toml")
        .to_string_lossy()
        .into_owned()
}

/// A stand-in for iproute2's `ip`: `fdN` is the CAN FD fixture at 1/8 Mbit/s,
/// `offN` the one in bus-off, `classicN` the classic one at 500 k, `garbage` fails
/// with another error; anything else does not exist (iproute2's message).
fn fake_ip() -> PathBuf {
    static IP: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    IP.get_or_init(write_fake_ip).clone()
}

fn write_fake_ip() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("amb-bus-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ip = dir.join("ip");
    let fx = root().join("tests/fixtures/ip-link");
    let script = format!(
        r#"#!/bin/sh
[ "$1 $2 $3 $4 $5 $6" = "-details -statistics -json link show dev" ] || {{ echo "unexpected: $*" >&2; exit 2; }}
n=$7
case "$n" in
  fd*) sed "s/\"ifname\":\"can0\"/\"ifname\":\"$n\"/" "{fx}/can0-fd.json" ;;
  off*) sed "s/\"ifname\":\"can0\"/\"ifname\":\"$n\"/" "{fx}/can0-busoff.json" ;;
  classic*) sed "s/\"ifname\":\"can1\"/\"ifname\":\"$n\"/" "{fx}/can1-classic.json" ;;
  garbage) echo "RTNETLINK answers: Operation not permitted" >&2; exit 2 ;;
  *) echo "Device \"$n\" does not exist." >&2; exit 1 ;;
esac
"#,
        fx = fx.display()
    );
    let tmp = dir.join("ip.tmp");
    std::fs::write(&tmp, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::rename(&tmp, &ip).unwrap();
    ip
}

fn amb(args: &[&str], ip: Option<&Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_amb"));
    c.args(args).current_dir(root());
    if let Some(ip) = ip {
        c.env("AMB_IP", ip);
    }
    c.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn an_interface_that_does_not_exist_is_refused_with_the_reason() {
    // The real `ip` of this host (no CAN in its kernel): `nosuch0` fails cleanly.
    let r = rig();
    let o = amb(&["bus", "check", "--bus", "nosuch0", &r, "--json"], None);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("nosuch0: the interface does not exist"),
        "{}",
        stderr(&o)
    );
    let v = json(&o);
    assert_eq!(v["ok"], false);
    assert_eq!(v["interfaces"][0]["name"], "nosuch0");
    assert_eq!(v["interfaces"][0]["exists"], false);
    assert_eq!(v["findings"][0]["severity"], "error");
    assert_eq!(v["findings"][0]["code"], "missing");

    // The controller's start check refuses it with the same reason (exit 1); without
    // the check, opening the socket fails (exit 2, the transport's message).
    let o = amb(&["controller", &r, "--bus", "nosuch0+nosuch1"], None);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("the controller refuses the bus nosuch0+nosuch1"),
        "{e}"
    );
    assert!(e.contains("nosuch1: the interface does not exist"), "{e}");
    let o = amb(
        &[
            "controller",
            &r,
            "--bus",
            "nosuch0+nosuch1",
            "--no-bus-check",
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cannot open CAN interface"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_input_is_exit_2() {
    let r = rig();
    for (args, want) in [
        (
            vec!["bus", "check", "--bus", "shm:amb"],
            "shared memory has no interface",
        ),
        (vec!["bus", "check", "--bus", "a+b+c"], "two joined by +"),
        (
            vec!["bus", "check", "--bus", "fd0", "/nonexistent/rig.toml"],
            "rig.toml",
        ),
    ] {
        let o = amb(&args, None);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
    // No iproute2: said so, exit 2 (the check could not be made), for the controller too.
    let none = Path::new("/nonexistent/ip");
    let o = amb(&["bus", "check", "--bus", "can0", &r], Some(none));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("install iproute2"), "{}", stderr(&o));
    let o = amb(&["controller", &r, "--bus", "can0"], Some(none));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("install iproute2"), "{}", stderr(&o));
    // `ip` failing for another reason: its message, exit 2.
    let o = amb(&["bus", "check", "--bus", "garbage", &r], Some(&fake_ip()));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("Operation not permitted"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn real_can_fd_interfaces_at_the_profiles_rates_are_carried() {
    let ip = fake_ip();
    let r = rig();
    let o = amb(
        &["bus", "check", "--bus", "fd0+fd1", &r, "--json"],
        Some(&ip),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["ok"], true);
    let i = &v["interfaces"][0];
    assert_eq!(i["kind"], "can");
    assert_eq!(i["mtu"], 72);
    assert_eq!(i["bitrate_bps"], 1_000_000);
    assert_eq!(i["data_bitrate_bps"], 8_000_000);
    assert_eq!(i["restart_ms"], 100);
    assert_eq!(i["state"], "ERROR-ACTIVE");
    // The loads are those of `amb bus load` for the expander (default profile, 10 kHz).
    let want = load::load(&BusProfile::default(), 10_000.0).unwrap();
    for k in 0..2 {
        assert_eq!(v["loads"][k]["rates"], "interface");
        assert_eq!(v["loads"][k]["load"].as_f64(), Some(want.channel_load[k]));
    }
    // 92.3 % and 81.8 %: warnings, no error.
    let codes: Vec<&str> = v["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["code"].as_str().unwrap())
        .collect();
    assert_eq!(codes, ["load-high", "load-high"]);

    // The text form names the facts.
    let o = amb(&["bus", "check", "--bus", "fd0+fd1", &r], Some(&ip));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("fd0: can, up"), "{t}");
    assert!(t.contains("bitrate 1000000 (sample point 0.750)"), "{t}");
    assert!(t.contains("load 92.3 %"), "{t}");
    assert!(t.contains("0 error(s), 2 warning(s)"), "{t}");
}

#[test]
fn bus_off_classic_mtu_and_overload_are_refused() {
    let ip = fake_ip();
    let r = rig();
    let cases: [(&str, &str); 3] = [
        (
            "off0+fd1",
            "off0: the controller is BUS-OFF (tx error counter 256)",
        ),
        ("classic0+classic1", "classic MTU 16"),
        // Both channels' frames on one 1/8 Mbit/s bus: 174 %.
        ("fd0", "bus load 174.1 %"),
    ];
    for (bus, want) in cases {
        let o = amb(&["bus", "check", "--bus", bus, &r], Some(&ip));
        assert_eq!(o.status.code(), Some(1), "{bus}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{bus}: {}", stderr(&o));
        // The controller refuses to start on it, naming the reason.
        let o = amb(
            &["controller", &r, "--bus", bus, "--wait-rig", "1"],
            Some(&ip),
        );
        assert_eq!(o.status.code(), Some(1), "{bus}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains("the controller refuses the bus"), "{bus}: {e}");
        assert!(e.contains(want), "{bus}: {e}");
    }
}
