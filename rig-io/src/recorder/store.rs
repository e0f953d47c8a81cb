//! Where records go: `DIR/drop-000042.mcap`, numbered by a drop counter that survives
//! restarts (`DIR/drop-counter`, rewritten atomically: temp file, fsync, rename), and a
//! retention limit that keeps the last N records, as an AMB controller keeps a fixed
//! number of buffers.

use std::path::{Path, PathBuf};

/// A record folder.
#[derive(Debug, Clone)]
pub struct Store {
    dir: PathBuf,
    keep: usize,
}

fn io(what: &str, p: &Path, e: std::io::Error) -> String {
    format!("{}: {what}: {e}", p.display())
}

impl Store {
    /// Open (create) `dir`, keeping at most `keep` records (≥ 1).
    pub fn open(dir: &Path, keep: usize) -> Result<Store, String> {
        if keep == 0 {
            return Err("the retention limit must keep at least 1 record".into());
        }
        std::fs::create_dir_all(dir).map_err(|e| io("cannot create the record folder", dir, e))?;
        Ok(Store {
            dir: dir.to_path_buf(),
            keep,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn counter_path(&self) -> PathBuf {
        self.dir.join("drop-counter")
    }

    /// The last drop number used (0 before the first).
    pub fn counter(&self) -> Result<u64, String> {
        let p = self.counter_path();
        match std::fs::read_to_string(&p) {
            Ok(t) => t.trim().parse::<u64>().map_err(|_| {
                format!(
                    "{}: not a drop counter (`{}`); fix or delete it",
                    p.display(),
                    t.trim().chars().take(40).collect::<String>()
                )
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
            Err(e) => Err(io("cannot read", &p, e)),
        }
    }

    /// Take the next drop number (persisted before the record is written) and its path.
    pub fn next_record(&self) -> Result<(u64, PathBuf), String> {
        let n = self.counter()? + 1;
        let p = self.counter_path();
        let tmp = self.dir.join("drop-counter.tmp");
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(|e| io("cannot write", &tmp, e))?;
            writeln!(f, "{n}").map_err(|e| io("cannot write", &tmp, e))?;
            f.sync_all().map_err(|e| io("cannot sync", &tmp, e))?;
        }
        std::fs::rename(&tmp, &p).map_err(|e| io("cannot replace", &p, e))?;
        Ok((n, self.record_path(n)))
    }

    pub fn record_path(&self, n: u64) -> PathBuf {
        self.dir.join(format!("drop-{n:06}.mcap"))
    }

    /// Record numbers present, ascending.
    pub fn records(&self) -> Result<Vec<u64>, String> {
        let mut v = Vec::new();
        let rd = std::fs::read_dir(&self.dir).map_err(|e| io("cannot list", &self.dir, e))?;
        for e in rd.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if let Some(num) = name
                .strip_prefix("drop-")
                .and_then(|s| s.strip_suffix(".mcap"))
                .and_then(|s| s.parse::<u64>().ok())
            {
                v.push(num);
            }
        }
        v.sort_unstable();
        Ok(v)
    }

    /// Delete the oldest records beyond the limit; returns the numbers removed.
    pub fn enforce_retention(&self) -> Result<Vec<u64>, String> {
        let all = self.records()?;
        let mut gone = Vec::new();
        if all.len() > self.keep {
            for n in &all[..all.len() - self.keep] {
                let p = self.record_path(*n);
                std::fs::remove_file(&p).map_err(|e| io("cannot remove", &p, e))?;
                gone.push(*n);
            }
        }
        Ok(gone)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_survives_reopen_and_retention_keeps_the_last() {
        let d = std::env::temp_dir().join(format!("amb-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let s = Store::open(&d, 3).unwrap();
        for _ in 0..5 {
            let (_, p) = s.next_record().unwrap();
            std::fs::write(p, b"x").unwrap();
            s.enforce_retention().unwrap();
        }
        let s2 = Store::open(&d, 3).unwrap();
        assert_eq!(s2.counter().unwrap(), 5);
        assert_eq!(s2.records().unwrap(), vec![3, 4, 5]);
        assert_eq!(s2.next_record().unwrap().0, 6);
        std::fs::write(d.join("drop-counter"), "garbage").unwrap();
        assert!(s2.counter().unwrap_err().contains("not a drop counter"));
        assert!(Store::open(&d, 0).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }
}
