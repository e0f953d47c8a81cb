//! What a summary was made from, so that a merge can refuse shards that are not parts
//! of one campaign: the digest of the campaign's definition (its file, the rig and
//! scenario files it names and the material files beside the rig) and the digest of the
//! `amb` binary that ran it. Two shards with the same two digests ran the same runs
//! with the same code; any other pair is refused by `amb campaign merge`.

use super::spec::Campaign;
use sha2::{Digest, Sha256};
use std::path::PathBuf;
use std::sync::OnceLock;

/// A file of the campaign's definition that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct ProvenanceError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the campaign's definition: the campaign file, its rig and scenario
/// files, and the material files the runs may name (in name order), each framed by its
/// role and length.
pub fn campaign_sha256(c: &Campaign) -> Result<String, ProvenanceError> {
    let read = |p: &PathBuf| {
        std::fs::read(p).map_err(|source| ProvenanceError {
            path: p.clone(),
            source,
        })
    };
    let mut h = Sha256::new();
    let mut part = |name: &str, bytes: &[u8]| {
        h.update(name.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    part("campaign", &read(&c.path)?);
    part("rig", &read(&c.rig_path)?);
    part("scenario", &read(&c.scenario_path)?);
    for p in &super::runner::material_files(c) {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        part(&format!("material {name}"), &read(p)?);
    }
    Ok(hex(h.finalize()))
}

/// SHA-256 of the running `amb` binary (read once per process), and its version:
/// `<version> <digest>`. A rebuild from other sources gives another digest.
pub fn software() -> &'static str {
    static S: OnceLock<String> = OnceLock::new();
    S.get_or_init(|| {
        let digest = std::env::current_exe()
            .and_then(std::fs::read)
            .map(|b| hex(Sha256::digest(&b)))
            .unwrap_or_else(|e| format!("unknown ({e})"));
        format!("{} {digest}", env!("CARGO_PKG_VERSION"))
    })
}
