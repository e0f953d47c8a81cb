//! Record integrity (issue 15, cases 3–5): every reader verifies the magics and every
//! CRC and refuses a damaged file naming the damage and `--recover`; recovery keeps
//! every intact chunk wherever the damage is and says exactly what was lost; a record
//! cut anywhere (a killed writer) ends on its last real speed sample, never on zero.
//!
//! The peer for what a file holds is the mcap crate's own readers (`MessageStream` with
//! CRC validation, the summary's chunk and message indexes), not the project's reader.

mod support;

use rig_io::recorder::{mcap_in, recover, replay};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn amb() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_amb"));
    c.current_dir(root());
    c
}

/// One test at a time: the real-time pair of the SIGKILL test must not compete with
/// the others for the two cores.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

const RIG: &str = "configs/rigs/expander.toml";
const SCENARIO: &str = "tests/fixtures/expander-bus-short.toml";

/// A test's bus processes; on drop they are killed and what they left in /dev/shm and
/// /tmp/iceoryx2 (new entries no live process holds) is removed.
struct Bus {
    before: BTreeSet<PathBuf>,
    children: Vec<Child>,
}

impl Bus {
    fn new() -> Bus {
        Bus {
            before: support::shm_entries(),
            children: Vec::new(),
        }
    }
}

impl Drop for Bus {
    fn drop(&mut self) {
        support::stop(&mut self.children, &self.before);
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-integrity-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A short lockstep record of the expander's drop (JSON channels, 2 kHz, 0.1 s before
/// and 0.25 s after the trigger).
fn record(dir: &Path, tag: &str) -> Vec<u8> {
    let mut bus = Bus::new();
    let name = format!("shm:integrity-{tag}-{}", std::process::id());
    let c = amb()
        .args(["controller", RIG, "--bus", &name, "--scenario", SCENARIO])
        .args([
            "--record",
            dir.to_str().unwrap(),
            "--record-encoding",
            "json",
        ])
        .args(["--record-rate", "2000", "--pretrigger", "0.1"])
        .args(["--record-length", "0.25"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    bus.children.push(c);
    let p = amb()
        .args(["plant", RIG, "--bus", &name, "--scenario", SCENARIO])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(p.success());
    let c = bus.children.pop().unwrap();
    assert!(c.wait_with_output().unwrap().status.success());
    std::fs::read(dir.join("drop-000001.mcap")).unwrap()
}

/// The top-level records: (opcode, offset, length of the whole record).
fn top_records(buf: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut p = 8;
    while p + 9 <= buf.len() {
        let op = buf[p];
        let len = u64::from_le_bytes(buf[p + 1..p + 9].try_into().unwrap()) as usize;
        out.push((op, p, 9 + len));
        if op == mcap::records::op::FOOTER {
            break;
        }
        p += 9 + len;
    }
    out
}

/// Messages per topic of a whole file, by the mcap crate (CRCs validated).
fn peer_topics(buf: &[u8]) -> BTreeMap<String, u64> {
    let mut n = BTreeMap::new();
    let stream =
        mcap::MessageStream::new_with_options(buf, mcap::read::Options::ValidateChunkCrcs.into())
            .unwrap();
    for m in stream {
        *n.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
    }
    n
}

/// Messages per topic of the chunk at `offset`, by the mcap crate's summary indexes.
fn peer_chunk_topics(buf: &[u8], offset: usize) -> BTreeMap<String, u64> {
    let summary = mcap::Summary::read(buf).unwrap().unwrap();
    let ci = summary
        .chunk_indexes
        .iter()
        .find(|c| c.chunk_start_offset == offset as u64)
        .expect("a chunk index for the chunk");
    let mut n = BTreeMap::new();
    if ci.message_index_offsets.is_empty() {
        return n; // a chunk of schema and channel records only
    }
    for (ch, entries) in summary.read_message_indexes(buf, ci).unwrap() {
        n.insert(ch.topic.clone(), entries.len() as u64);
    }
    n
}

fn recovered(buf: &[u8]) -> (mcap_in::Scan, Vec<u8>) {
    let mut out = std::io::Cursor::new(Vec::new());
    let scan = recover::recover(buf, &mut out).expect("recovery");
    (scan, out.into_inner())
}

fn chunks(buf: &[u8]) -> Vec<(usize, usize)> {
    top_records(buf)
        .into_iter()
        .filter(|r| r.0 == mcap::records::op::CHUNK)
        .map(|r| (r.1, r.2))
        .collect()
}

fn minus(a: &BTreeMap<String, u64>, b: &BTreeMap<String, u64>) -> BTreeMap<String, u64> {
    a.iter()
        .map(|(t, n)| (t.clone(), n - b.get(t).copied().unwrap_or(0)))
        .filter(|(_, n)| *n > 0)
        .collect()
}

#[test]
fn every_reader_refuses_damage_and_recovery_keeps_every_intact_chunk() {
    let _one = serial();
    let dir = temp_dir("damage");
    let good = record(&dir, "damage");
    let all = peer_topics(&good);
    let total: u64 = all.values().sum();
    let ch = chunks(&good);
    assert!(ch.len() >= 4, "{} chunks", ch.len());
    // The whole file: read, nothing lost.
    let rep = replay::read(&good).expect("the whole record reads");
    assert_eq!(rep.incomplete_cycles, 0);
    let (scan, _) = recovered(&good);
    assert!(
        scan.is_intact() && scan.lost.is_empty(),
        "{:?}",
        scan.damage
    );

    // One flipped bit in a message of a middle chunk: exactly that chunk is lost,
    // every other message is kept, and the loss is reported per topic.
    let (at, len) = ch[ch.len() / 2];
    let mut flip = good.clone();
    flip[at + len - 100] ^= 0x04;
    let e = replay::read(&flip).unwrap_err().to_string();
    assert!(
        e.contains("CRC mismatch")
            && e.contains(&format!("chunk at byte {at}"))
            && e.contains("--recover"),
        "{e}"
    );
    let lost_peer = peer_chunk_topics(&good, at);
    let (scan, out) = recovered(&flip);
    assert_eq!(scan.lost.chunks, 1);
    assert!(scan.lost.messages_exact);
    assert_eq!(scan.lost.messages, lost_peer, "{}", scan.lost.text());
    assert_eq!(peer_topics(&out), minus(&all, &lost_peer));
    assert_eq!(
        scan.message_count() + scan.lost.message_count(),
        total,
        "kept and lost add up"
    );
    // The recovered file says what its source lost, and reads (its split cycles left
    // out, not zero-filled).
    let rep = replay::read(&out).expect("the recovered file reads");
    let rec = rep.recovered.as_ref().expect("amb_hil.recovered metadata");
    assert_eq!(
        rec["messages_lost"],
        lost_peer.values().sum::<u64>().to_string()
    );
    assert!(rep
        .samples
        .iter()
        .all(|s| s.position_m.len() == rep.axes.len() && !s.current_cmd_a.is_empty()));

    // A flipped bit in a chunk's length field breaks the framing: that chunk is lost,
    // the reader finds the next intact chunk and keeps all the rest.
    let (at2, _) = ch[1];
    let mut framing = good.clone();
    framing[at2 + 4] ^= 0x20;
    let lost_peer = peer_chunk_topics(&good, at2);
    let (scan, out) = recovered(&framing);
    assert!(!scan.is_intact());
    assert_eq!(
        peer_topics(&out),
        minus(&all, &lost_peer),
        "{:?}",
        scan.damage
    );
    assert_eq!(scan.lost.messages, lost_peer, "{}", scan.lost.text());

    // A flipped bit in the first chunk, which holds the schema and channel records:
    // the summary's copies keep every other chunk's messages readable.
    let (at0, len0) = ch[0];
    let mut first = good.clone();
    first[at0 + len0 - 20] ^= 0x01;
    let lost_peer = peer_chunk_topics(&good, at0);
    let (scan, out) = recovered(&first);
    assert_eq!(scan.lost.chunks, 1, "{:?}", scan.damage);
    assert_eq!(peer_topics(&out), minus(&all, &lost_peer));
    assert!(scan.message_count() > total / 2);

    // A flipped bit outside the chunks (a message index): every chunk's CRC holds, the
    // data section's does not; nothing is lost.
    let mi = top_records(&good)
        .into_iter()
        .find(|r| r.0 == mcap::records::op::MESSAGE_INDEX)
        .unwrap();
    let mut index = good.clone();
    index[mi.1 + mi.2 - 3] ^= 0x01;
    let e = replay::read(&index).unwrap_err().to_string();
    assert!(e.contains("data section CRC"), "{e}");
    let (scan, out) = recovered(&index);
    assert!(scan.lost.is_empty(), "{}", scan.lost.text());
    assert_eq!(peer_topics(&out), all);

    // The closing magic zeroed: refused, and recovered with nothing lost.
    let mut magic = good.clone();
    let n = magic.len();
    magic[n - 8..].fill(0);
    let e = replay::read(&magic).unwrap_err().to_string();
    assert!(e.contains("closing magic"), "{e}");
    let (scan, out) = recovered(&magic);
    assert!(scan.lost.is_empty());
    assert_eq!(peer_topics(&out), all);

    // Every reader, through the command line: refused with exit 2 (bad input, as every
    // input error of `amb`), the file and the damage named, `--recover` pointed to.
    let flip_f = dir.join("flip.mcap");
    std::fs::write(&flip_f, &flip).unwrap();
    let magic_f = dir.join("magic.mcap");
    std::fs::write(&magic_f, &magic).unwrap();
    for (f, what) in [(&flip_f, "CRC mismatch"), (&magic_f, "closing magic")] {
        let s = f.to_str().unwrap();
        for args in [
            vec!["replay", s, "--no-plots"],
            vec!["replay", s, "--json", "--no-plots"],
            vec!["replay", s, "--controller", RIG],
            vec![
                "replay",
                s,
                "--to-bus",
                "shm:integrity-none",
                "--rate",
                "max",
            ],
            vec!["analyze", s],
        ] {
            let o = amb().args(&args).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(
                err.contains(s) && err.contains(what) && err.contains("--recover"),
                "{args:?}: {err}"
            );
        }
    }
    // `--recover` on the command line: a whole file at OUT and the loss in words.
    let out = dir.join("flip-recovered.mcap");
    let o = amb()
        .args([
            "replay",
            flip_f.to_str().unwrap(),
            "--recover",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("CRC mismatch") && text.contains("1 chunks dropped"),
        "{text}"
    );
    let o = amb()
        .args(["replay", out.to_str().unwrap(), "--no-plots"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("its source lost"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_sim_file_is_refused_by_analyze_and_recovered_whole_but_the_chunk() {
    let _one = serial();
    let dir = temp_dir("sim");
    let f = dir.join("sim.mcap");
    let o = amb()
        .args([
            "sim",
            RIG,
            "--duration",
            "0.05",
            "--out",
            f.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let good = std::fs::read(&f).unwrap();
    let all = peer_topics(&good);
    for (what, at) in [
        ("CRC mismatch", None),
        ("closing magic", Some(good.len() - 8)),
    ] {
        let mut bad = good.clone();
        match at {
            Some(i) => bad[i..].fill(0),
            None => {
                let (c, len) = chunks(&good)[0];
                bad[c + len / 2] ^= 0x08;
            }
        }
        let b = dir.join("bad.mcap");
        std::fs::write(&b, &bad).unwrap();
        let o = amb()
            .args(["analyze", b.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("bad.mcap") && err.contains(what) && err.contains("--recover"),
            "{err}"
        );
        let (scan, out) = recovered(&bad);
        if at.is_some() {
            assert!(scan.lost.is_empty());
            assert_eq!(peer_topics(&out), all);
        } else {
            assert_eq!(scan.lost.chunks, 1);
            assert_eq!(
                scan.message_count() + scan.lost.message_count(),
                all.values().sum::<u64>()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The speed of the last `/amb/speed` message of a whole file, by the mcap crate and
/// serde_json (the record's JSON channels), rad/s.
fn peer_last_speed(buf: &[u8]) -> f64 {
    let mut last = None;
    for m in mcap::MessageStream::new(buf).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/amb/speed" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            last = v["speed_rad_s"].as_f64();
        }
    }
    last.expect("a speed message")
}

#[test]
fn a_record_cut_anywhere_ends_on_its_last_real_speed_sample() {
    let _one = serial();
    let dir = temp_dir("cut");
    let good = record(&dir, "cut");
    // The chunks after the record's metadata (a file cut before it is no record).
    let meta = top_records(&good)
        .into_iter()
        .find(|r| r.0 == mcap::records::op::METADATA)
        .unwrap();
    let ch: Vec<_> = chunks(&good).into_iter().filter(|c| c.0 > meta.1).collect();
    assert!(ch.len() >= 3, "{} chunks", ch.len());
    // Every byte offset around every chunk's end (where what is intact changes): the
    // recovered record's last sample has the speed of its last speed message.
    let mut split = 0;
    for &(at, len) in &ch[..ch.len() - 1] {
        let end = at + len;
        for cut in end.saturating_sub(40)..(end + 40).min(good.len()) {
            let (_, out) = recovered(&good[..cut]);
            let rep = replay::read(&out).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
            let Some(last) = rep.samples.last() else {
                continue;
            };
            assert_eq!(
                last.speed_rad_s.to_bits(),
                peer_last_speed(&out).to_bits(),
                "cut at {cut}: cycle {} speed {}",
                last.cycle,
                last.speed_rad_s
            );
            split += rep.incomplete_cycles;
        }
    }
    // The chunks end inside a cycle's messages: the check saw split cycles.
    assert!(split > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording controller killed with SIGKILL mid-record (real-time plant), its
/// record recovered on the command line: the recovered file, the end speed `amb
/// replay` reports and the speed of the file's last speed message, rpm.
fn killed_and_recovered(attempt: u32) -> (PathBuf, f64, f64) {
    let dir = temp_dir(&format!("kill{attempt}"));
    let mut bus = Bus::new();
    let name = format!("shm:integrity-kill{attempt}-{}", std::process::id());
    let c = amb()
        .args(["controller", RIG, "--bus", &name, "--scenario", SCENARIO])
        .args([
            "--record",
            dir.to_str().unwrap(),
            "--record-encoding",
            "json",
        ])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    bus.children.push(c);
    let p = amb()
        .args(["plant", RIG, "--bus", &name, "--scenario", SCENARIO])
        .args([
            "--clock",
            "realtime",
            "--duration",
            "4",
            "--amp-timeout",
            "0.02",
        ])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    bus.children.push(p);
    // SIGKILL once the record has several chunks on disk.
    let rec = dir.join("drop-000001.mcap");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&rec).map(|m| m.len()).unwrap_or(0) < 300_000
        && t0.elapsed().as_secs() < 30
    {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let mut c = bus.children.remove(0);
    // SAFETY: plain kill(2) of our own child.
    unsafe {
        libc::kill(c.id() as i32, libc::SIGKILL);
    }
    let _ = c.wait();
    drop(bus);
    let f = rec.to_str().unwrap();
    let out = dir.join("recovered.mcap");
    let o: Output = amb()
        .args(["replay", f, "--recover", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    // The kill lands inside a write (the unfinished tail is lost "to the end") or,
    // rarely, between two (the last record is whole: "nothing lost"); either way the
    // file has no summary and footer.
    assert!(
        text.contains("truncated")
            && (text.contains("to the end") || text.contains("nothing lost")),
        "{text}"
    );
    let o = amb()
        .args(["replay", out.to_str().unwrap(), "--json", "--no-plots"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let end_rpm = v["analysis"]["positions"]["speed_at_end_rpm"]
        .as_f64()
        .unwrap();
    let peer_rpm = amb_units::rad_s_to_rpm(peer_last_speed(&std::fs::read(&out).unwrap()));
    (dir, end_rpm, peer_rpm)
}

#[test]
fn after_a_real_sigkill_the_recovered_record_ends_on_its_last_speed_sample() {
    let _one = serial();
    // The kill must find the rotor spinning. On a loaded machine the real-time rig
    // can trip before the spin-up (the record is then an alarm's, at rest): that run
    // says nothing about the end speed, so it is repeated (at most 3 runs).
    let mut attempt = 0;
    let (dir, end_rpm, peer_rpm) = loop {
        attempt += 1;
        let r = killed_and_recovered(attempt);
        if r.2 > 100.0 || attempt == 3 {
            break r;
        }
        eprintln!(
            "run {attempt}: the record ends at rest ({} rpm), again",
            r.2
        );
        let _ = std::fs::remove_dir_all(&r.0);
    };
    assert!(peer_rpm > 100.0, "{peer_rpm} rpm");
    assert!(
        (end_rpm - peer_rpm).abs() <= 1e-9 * peer_rpm,
        "end {end_rpm} rpm, last speed sample {peer_rpm} rpm"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
