//! The logbook's one error type; the `amb` command line turns it into its message.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LogbookError {
    #[error("{path}: not a readable logbook ({detail}); the file is left as it is — restore it from a copy or start a new one with --db")]
    Corrupt { path: PathBuf, detail: String },
    #[error("{path}: logbook schema version {found} is newer than this amb's ({known}); use a newer amb")]
    NewerSchema {
        path: PathBuf,
        found: i64,
        known: i64,
    },
    #[error("{path}: {detail}")]
    Open { path: PathBuf, detail: String },
    #[error("no bearing set installed for rig `{rig}`, bearing `{bearing}`: start one with `amb logbook install --rig {rig} --bearing {bearing} --serial S`")]
    NoBearingSet { rig: String, bearing: String },
    #[error("{record}: recorded {time}, before the first bearing set of rig `{rig}`, bearing `{bearing}` was installed ({first}); install the set it was dropped on with its --date (or, while the first set holds no drops, install its serial again with the right --date), or check the record's time")]
    BeforeFirstSet {
        rig: String,
        bearing: String,
        record: String,
        time: String,
        first: String,
    },
    #[error("no bearing `{bearing}`{} in the logbook (known: {known})", rig.as_ref().map(|r| format!(" on rig `{r}`")).unwrap_or_default())]
    UnknownBearing {
        rig: Option<String>,
        bearing: String,
        known: String,
    },
    #[error("bad {what}: {detail}")]
    Input { what: String, detail: String },
    #[error("logbook database: {0}")]
    Sql(#[from] rusqlite::Error),
}

impl LogbookError {
    /// A bad input value: `what` it is and what is wrong with it.
    pub(crate) fn input(what: &str, detail: String) -> Self {
        LogbookError::Input {
            what: what.into(),
            detail,
        }
    }
}
