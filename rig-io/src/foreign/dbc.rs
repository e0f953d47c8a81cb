//! A DBC file of someone else's rig, read into a [`Dbc`]: its messages, signals,
//! multiplexing, float signals, value tables, attributes (cycle times, CAN FD) and
//! comments. Resolving `"Msg.Sig"` gives a [`SignalRef`] the loop decodes with.
//!
//! What is read:
//! - `BO_ <id> <name>: <length> <sender>`: bit 31 of the id marks an extended (29-bit)
//!   id, as DBC writes it; a length above 8 must be a CAN FD length and makes the
//!   message FD. `VECTOR__INDEPENDENT_SIG_MSG` (Vector's holder of unplaced signals) is
//!   skipped with its signals.
//! - ` SG_ <name> [M|m<k>] : <start>|<length>@<1|0><+|-> (<factor>,<offset>)
//!   [<min>|<max>] "<unit>" <receivers>`: Intel (`@1`) or Motorola (`@0`), signed or
//!   not, simple multiplexing (one `M` multiplexor per message, `m<k>` signals).
//! - `SIG_VALTYPE_ <id> <signal> : 1|2;` float32 / float64; `VAL_` value names per
//!   signal; `VAL_TABLE_` named tables; `CM_` comments (network, node, message, signal);
//!   `BA_DEF_` / `BA_DEF_DEF_` / `BA_` attributes, of which `GenMsgCycleTime` (ms,
//!   INT or FLOAT; stored in seconds; the default applies, 0 means not periodic) and
//!   `VFrameFormat` (`StandardCAN_FD` / `ExtendedCAN_FD`, or 14 / 15) are interpreted.
//! - Everything else (`NS_`, `BS_`, `EV_`, `BA_DEF_REL_`, `SIG_GROUP_`, …) is skipped;
//!   a keyword nobody knows is skipped with a warning.
//!
//! Errors carry the line and what is wrong ([`DbcError`]); things that are suspicious
//! but decodable (overlapping signals, comments or values for unknown messages,
//! unknown statements) are [`Warning`]s in `Dbc::warnings`. No input makes the parser
//! panic (a seeded mutation test feeds it thousands of broken files).

use super::signal::{
    BitField, ByteOrder, FieldError, MessageRef, MuxCondition, SignalCodec, SignalRef, ValueType,
};
use crate::frame::FD_LENGTHS;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Bit 31 of a DBC message id: the id is extended (29 bits).
pub const EXTENDED_FLAG: u32 = 0x8000_0000;

/// A parsed DBC file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Dbc {
    /// `VERSION "…"`.
    pub version: String,
    /// `BU_:` nodes.
    pub nodes: Vec<String>,
    /// Every message, in the file's order.
    pub messages: Vec<Message>,
    /// `VAL_TABLE_` tables by name: raw value → name.
    pub value_tables: BTreeMap<String, Vec<(i64, String)>>,
    /// `BA_DEF_` definitions by attribute name.
    pub attribute_defs: BTreeMap<String, AttributeDef>,
    /// `BA_` values of the network itself.
    pub attributes: BTreeMap<String, AttrValue>,
    /// `CM_ "…";` (the network's comment).
    pub comment: Option<String>,
    /// `CM_ BU_ <node> "…";`.
    pub node_comments: BTreeMap<String, String>,
    /// Suspicious but decodable things, with their lines.
    pub warnings: Vec<Warning>,
    by_id: HashMap<u32, usize>,
    by_name: HashMap<String, usize>,
}

/// One `BO_` message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The CAN identifier (11 or 29 bits, without the DBC's bit 31).
    pub id: u32,
    pub extended: bool,
    pub name: String,
    /// Payload bytes.
    pub length: usize,
    pub sender: String,
    pub signals: Vec<Signal>,
    /// A CAN FD frame (`VFrameFormat` FD, or a length above 8).
    pub fd: bool,
    /// `GenMsgCycleTime` in seconds; `None` for an event message.
    pub cycle_time_s: Option<f64>,
    pub comment: Option<String>,
    /// Every `BA_ … BO_` value of the message.
    pub attributes: BTreeMap<String, AttrValue>,
    /// Line of the `BO_`.
    pub line: usize,
}

/// A signal's role in multiplexing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mux {
    /// In every frame of its message.
    Plain,
    /// `M`: its value says which `m<k>` signals a frame carries.
    Multiplexor,
    /// `m<k>`: in the frames whose multiplexor is `k`.
    Multiplexed(u64),
}

/// One `SG_` signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub name: String,
    /// The DBC's start bit (Intel: the LSB; Motorola: the MSB, sawtooth numbering).
    pub start_bit: u32,
    pub length: u32,
    pub byte_order: ByteOrder,
    pub signed: bool,
    pub value_type: ValueType,
    pub factor: f64,
    pub offset: f64,
    /// The DBC's physical range (`[0|0]` often means "none given").
    pub min: f64,
    pub max: f64,
    pub unit: String,
    pub receivers: Vec<String>,
    pub mux: Mux,
    /// `VAL_` names: raw value → name.
    pub values: Vec<(i64, String)>,
    pub comment: Option<String>,
    pub attributes: BTreeMap<String, AttrValue>,
    /// Line of the `SG_`.
    pub line: usize,
    field: BitField,
}

/// An attribute value (`BA_`, `BA_DEF_DEF_`).
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    Number(f64),
    Text(String),
}

/// What an attribute holds (`BA_DEF_`).
#[derive(Debug, Clone, PartialEq)]
pub enum AttrKind {
    Int { min: f64, max: f64 },
    Hex { min: f64, max: f64 },
    Float { min: f64, max: f64 },
    String,
    Enum(Vec<String>),
}

/// One `BA_DEF_`.
#[derive(Debug, Clone, PartialEq)]
pub struct AttributeDef {
    /// `BU_`, `BO_`, `SG_`, `EV_` or `""` (the network).
    pub object: String,
    pub kind: AttrKind,
    /// `BA_DEF_DEF_`.
    pub default: Option<AttrValue>,
}

/// Why a DBC text was refused: the line and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct DbcError {
    pub line: usize,
    pub kind: DbcErrorKind,
}

/// What is wrong on a DBC line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbcErrorKind {
    #[error("{what}: {text:?} is not a number")]
    BadNumber { what: &'static str, text: String },
    #[error("expected {expected}, found {found}")]
    Expected {
        expected: &'static str,
        found: String,
    },
    #[error("a string is not closed (no '\"' before the end of the file)")]
    UnclosedString,
    #[error("{statement} is not terminated by ';'")]
    Unterminated { statement: String },
    #[error("identifier {id:#x}: {reason}")]
    BadId { id: u32, reason: &'static str },
    #[error("message {message}: length {length} is not a CAN (0–8) or CAN FD length (12, 16, 20, 24, 32, 48, 64)")]
    BadLength { message: String, length: u64 },
    #[error("message {message} (id {id:#x}) repeats the id of {first} (line {first_line})")]
    DuplicateMessageId {
        message: String,
        id: u32,
        first: String,
        first_line: usize,
    },
    #[error("message name {message} repeats line {first_line}'s")]
    DuplicateMessageName { message: String, first_line: usize },
    #[error("message {message}: signal {signal} appears twice")]
    DuplicateSignal { message: String, signal: String },
    #[error("signal {signal} outside a message (no BO_ before it)")]
    SignalOutsideMessage { signal: String },
    #[error("signal {signal}: {source}")]
    BadField {
        signal: String,
        #[source]
        source: FieldError,
    },
    #[error("signal {signal} needs {needed} bytes, its message {message} has {length}")]
    SignalBeyondMessage {
        message: String,
        signal: String,
        needed: usize,
        length: usize,
    },
    #[error("signal {signal}: factor 0 (no value could be encoded)")]
    ZeroFactor { signal: String },
    #[error("signal {signal}: {mux:?} is not M or m<value> (multiplexing)")]
    BadMux { signal: String, mux: String },
    #[error("signal {signal}: extended multiplexing ({mux}) is not supported, only M and m<k>")]
    ExtendedMux { signal: String, mux: String },
    #[error("message {message}: signal {signal} is multiplexed (m{value}) but the message has no multiplexor (M)")]
    MultiplexedWithoutMultiplexor {
        message: String,
        signal: String,
        value: u64,
    },
    #[error(
        "message {message}: two multiplexors, {first} and {second} (only simple multiplexing)"
    )]
    TwoMultiplexors {
        message: String,
        first: String,
        second: String,
    },
    #[error("SIG_VALTYPE_ for {target}, which no BO_/SG_ defines")]
    UnknownValtypeTarget { target: String },
    #[error("SIG_VALTYPE_ {value}: 0 (integer), 1 (float32) or 2 (float64)")]
    BadValtype { value: String },
    #[error("signal {signal}: a {value_type:?} signal has {want} bits, it has {length}")]
    FloatLength {
        signal: String,
        value_type: ValueType,
        want: u32,
        length: u32,
    },
    #[error("unexpected {found}: a statement starts with a keyword")]
    Unexpected { found: String },
}

/// Something suspicious in a DBC that still decodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub line: usize,
    pub what: WarningKind,
}

/// What is suspicious.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WarningKind {
    #[error("message {message}: signals {a} and {b} share bits")]
    Overlap {
        message: String,
        a: String,
        b: String,
    },
    #[error("{statement} for {target}, which no BO_/SG_ defines (ignored)")]
    UnknownTarget { statement: String, target: String },
    #[error("unknown statement {keyword} (skipped)")]
    UnknownStatement { keyword: String },
    #[error("{statement} for undefined attribute {name}")]
    UndefinedAttribute { statement: String, name: String },
    #[error("message {message}: GenMsgCycleTime {ms} ms is not a cycle time (ignored)")]
    BadCycleTime { message: String, ms: f64 },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.what)
    }
}

/// Reading a DBC file.
#[derive(Debug, thiserror::Error)]
pub enum DbcFileError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parse {
        path: PathBuf,
        #[source]
        source: DbcError,
    },
}

/// Looking a signal or message up by name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LookupError {
    #[error("{0:?} is not <message>.<signal>")]
    BadName(String),
    #[error("no message {0} in the DBC")]
    NoMessage(String),
    #[error("message {message} has no signal {signal}")]
    NoSignal { message: String, signal: String },
}

// ---------------------------------------------------------------- tokens

#[derive(Debug, Clone, PartialEq)]
enum Kind<'a> {
    Word(&'a str),
    Str(String),
    Punct(char),
}

#[derive(Debug, Clone)]
struct Tok<'a> {
    kind: Kind<'a>,
    line: usize,
    /// First token on its line, with no whitespace before it.
    at_column_0: bool,
}

/// `expected` was wanted on `line`; `found` came instead (`None`: the line ended).
fn unexpected(line: usize, found: Option<&Tok>, expected: &'static str) -> DbcError {
    err(
        found.map_or(line, |t| t.line),
        DbcErrorKind::Expected {
            expected,
            found: found.map_or_else(|| "the end of the line".into(), Tok::describe),
        },
    )
}

impl Tok<'_> {
    fn describe(&self) -> String {
        match &self.kind {
            Kind::Word(w) => format!("{w:?}"),
            Kind::Str(s) => format!("string {s:?}"),
            Kind::Punct(c) => format!("{c:?}"),
        }
    }
}

fn err(line: usize, kind: DbcErrorKind) -> DbcError {
    DbcError { line, kind }
}

const PUNCT: &[u8] = b":|@()[],;";

fn tokenize(text: &str) -> Result<Vec<Tok<'_>>, DbcError> {
    let b = text.as_bytes();
    let mut toks = Vec::new();
    let (mut i, mut line, mut line_start, mut indented) = (0usize, 1usize, true, false);
    while let Some(&c) = b.get(i) {
        match c {
            b'\n' => {
                line += 1;
                line_start = true;
                indented = false;
                i += 1;
            }
            c if c.is_ascii_whitespace() => {
                indented = true;
                i += 1;
            }
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while b.get(i).is_some_and(|&c| c != b'\n') {
                    i += 1;
                }
            }
            b'"' => {
                let start_line = line;
                let col0 = line_start && !indented;
                let mut s = Vec::new();
                i += 1;
                loop {
                    match b.get(i) {
                        None => return Err(err(start_line, DbcErrorKind::UnclosedString)),
                        Some(b'"') => {
                            i += 1;
                            break;
                        }
                        Some(b'\\') if matches!(b.get(i + 1), Some(b'"') | Some(b'\\')) => {
                            s.push(b[i + 1]);
                            i += 2;
                        }
                        Some(&c) => {
                            if c == b'\n' {
                                line += 1;
                            }
                            s.push(c);
                            i += 1;
                        }
                    }
                }
                toks.push(Tok {
                    kind: Kind::Str(String::from_utf8_lossy(&s).into_owned()),
                    line: start_line,
                    at_column_0: col0,
                });
                line_start = false;
            }
            c if PUNCT.contains(&c) => {
                toks.push(Tok {
                    kind: Kind::Punct(c as char),
                    line,
                    at_column_0: line_start && !indented,
                });
                line_start = false;
                i += 1;
            }
            _ => {
                let start = i;
                while b
                    .get(i)
                    .is_some_and(|&c| !c.is_ascii_whitespace() && !PUNCT.contains(&c) && c != b'"')
                {
                    i += 1;
                }
                // Split only at ASCII bytes, so both ends are char boundaries.
                let w = text.get(start..i).unwrap_or("");
                toks.push(Tok {
                    kind: Kind::Word(w),
                    line,
                    at_column_0: line_start && !indented,
                });
                line_start = false;
            }
        }
    }
    Ok(toks)
}

/// Keywords that start a statement; a statement missing its `;` ends at the next one.
const KEYWORDS: &[&str] = &[
    "VERSION",
    "NS_",
    "BS_",
    "BU_",
    "BO_",
    "SG_",
    "CM_",
    "BA_DEF_",
    "BA_DEF_DEF_",
    "BA_",
    "VAL_",
    "VAL_TABLE_",
    "SIG_VALTYPE_",
    "EV_",
    "ENVVAR_DATA_",
    "SGTYPE_",
    "SGTYPE_VAL_",
    "BA_DEF_SGTYPE_",
    "BA_SGTYPE_",
    "SIG_TYPE_REF_",
    "SIG_GROUP_",
    "SIG_MUL_VAL_",
    "SG_MUL_VAL_",
    "BO_TX_BU_",
    "BA_DEF_REL_",
    "BA_REL_",
    "BA_DEF_DEF_REL_",
    "BU_SG_REL_",
    "BU_EV_REL_",
    "BU_BO_REL_",
    "CAT_DEF_",
    "CAT_",
    "FILTER",
];

fn is_keyword(t: &Tok) -> bool {
    matches!(t.kind, Kind::Word(w) if KEYWORDS.contains(&w))
}

struct Cursor<'a> {
    toks: Vec<Tok<'a>>,
    i: usize,
}

impl<'a> Cursor<'a> {
    fn peek(&self) -> Option<&Tok<'a>> {
        self.toks.get(self.i)
    }

    fn next(&mut self) -> Option<Tok<'a>> {
        let t = self.toks.get(self.i).cloned();
        if t.is_some() {
            self.i += 1;
        }
        t
    }

    /// The next token if it is on `line`.
    fn on_line(&mut self, line: usize) -> Option<Tok<'a>> {
        if self.peek().is_some_and(|t| t.line == line) {
            self.next()
        } else {
            None
        }
    }

    fn word_on_line(&mut self, line: usize, expected: &'static str) -> Result<&'a str, DbcError> {
        match self.on_line(line) {
            Some(Tok {
                kind: Kind::Word(w),
                ..
            }) => Ok(w),
            other => Err(unexpected(line, other.as_ref(), expected)),
        }
    }

    fn punct_on_line(
        &mut self,
        line: usize,
        c: char,
        expected: &'static str,
    ) -> Result<(), DbcError> {
        match self.on_line(line) {
            Some(Tok {
                kind: Kind::Punct(p),
                ..
            }) if p == c => Ok(()),
            other => Err(unexpected(line, other.as_ref(), expected)),
        }
    }

    /// The tokens of a `;`-terminated statement (without the `;`).
    fn statement(&mut self, keyword: &str, line: usize) -> Result<Vec<Tok<'a>>, DbcError> {
        let mut out = Vec::new();
        loop {
            match self.peek() {
                None => break,
                Some(t) if t.at_column_0 && is_keyword(t) => break,
                Some(Tok {
                    kind: Kind::Punct(';'),
                    ..
                }) => {
                    self.next();
                    return Ok(out);
                }
                Some(_) => {
                    if let Some(t) = self.next() {
                        out.push(t);
                    }
                }
            }
        }
        Err(err(
            line,
            DbcErrorKind::Unterminated {
                statement: keyword.to_string(),
            },
        ))
    }

    /// Skip to the next statement: past a `;`, or up to a keyword or a line at column 0.
    fn skip_statement(&mut self) {
        while let Some(t) = self.peek() {
            if t.at_column_0 || (is_keyword(t) && self.starts_line()) {
                return;
            }
            let semi = t.kind == Kind::Punct(';');
            self.next();
            if semi {
                return;
            }
        }
    }

    /// The next token is the first on its line.
    fn starts_line(&self) -> bool {
        match (
            self.i.checked_sub(1).and_then(|k| self.toks.get(k)),
            self.peek(),
        ) {
            (Some(prev), Some(t)) => prev.line != t.line,
            _ => true,
        }
    }
}

// ---------------------------------------------------------------- numbers

fn num(t: &str, what: &'static str, line: usize) -> Result<f64, DbcError> {
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(err(
            line,
            DbcErrorKind::BadNumber {
                what,
                text: t.to_string(),
            },
        )),
    }
}

fn int_u32(t: &str, what: &'static str, line: usize) -> Result<u32, DbcError> {
    t.parse::<u32>().map_err(|_| {
        err(
            line,
            DbcErrorKind::BadNumber {
                what,
                text: t.to_string(),
            },
        )
    })
}

fn int_i64(t: &str, what: &'static str, line: usize) -> Result<i64, DbcError> {
    if let Ok(v) = t.parse::<i64>() {
        return Ok(v);
    }
    // "3.0" and the like: an integral float within i64.
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e18 => Ok(v as i64),
        _ => Err(err(
            line,
            DbcErrorKind::BadNumber {
                what,
                text: t.to_string(),
            },
        )),
    }
}

// ---------------------------------------------------------------- statements kept for later

struct Deferred<'a> {
    keyword: &'a str,
    line: usize,
    toks: Vec<Tok<'a>>,
}

impl Dbc {
    /// Read a DBC file: UTF-8, or (as many tools write them) Latin-1.
    pub fn read(path: &Path) -> Result<Dbc, DbcFileError> {
        let bytes = std::fs::read(path).map_err(|source| DbcFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let text = match String::from_utf8(bytes) {
            Ok(t) => t,
            Err(e) => e.into_bytes().iter().map(|&b| b as char).collect(),
        };
        Dbc::parse(&text).map_err(|source| DbcFileError::Parse {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Parse DBC text.
    pub fn parse(text: &str) -> Result<Dbc, DbcError> {
        let mut c = Cursor {
            toks: tokenize(text)?,
            i: 0,
        };
        let mut dbc = Dbc::default();
        let mut deferred: Vec<Deferred> = Vec::new();
        // Inside a skipped message (VECTOR__INDEPENDENT_SIG_MSG): its signals are dropped.
        let mut skipping_message = false;
        while let Some(t) = c.next() {
            let line = t.line;
            let kw = match t.kind {
                Kind::Word(w) => w,
                _ => {
                    return Err(err(
                        line,
                        DbcErrorKind::Unexpected {
                            found: t.describe(),
                        },
                    ))
                }
            };
            match kw {
                "VERSION" => {
                    if let Some(Tok {
                        kind: Kind::Str(s), ..
                    }) = c.on_line(line)
                    {
                        dbc.version = s;
                    }
                }
                "NS_" => {
                    // `NS_ :` and its indented list of names.
                    while c.peek().is_some_and(|t| !t.at_column_0) {
                        c.next();
                    }
                }
                "BS_" => while c.on_line(line).is_some() {},
                "BU_" => {
                    while let Some(t) = c.on_line(line) {
                        if let Kind::Word(w) = t.kind {
                            dbc.nodes.push(w.to_string());
                        }
                    }
                }
                "BO_" => {
                    let m = parse_message(&mut c, line)?;
                    skipping_message = m.name == "VECTOR__INDEPENDENT_SIG_MSG";
                    if !skipping_message {
                        dbc.add_message(m)?;
                    }
                }
                "SG_" => {
                    let s = parse_signal(&mut c, line)?;
                    if skipping_message {
                        continue;
                    }
                    let Some(m) = dbc.messages.last_mut() else {
                        return Err(err(
                            line,
                            DbcErrorKind::SignalOutsideMessage { signal: s.name },
                        ));
                    };
                    add_signal(m, s)?;
                }
                "CM_" | "BA_DEF_" | "BA_DEF_DEF_" | "BA_" | "VAL_" | "VAL_TABLE_"
                | "SIG_VALTYPE_" => {
                    let toks = c.statement(kw, line)?;
                    deferred.push(Deferred {
                        keyword: kw,
                        line,
                        toks,
                    });
                }
                k if KEYWORDS.contains(&k) => c.skip_statement(),
                other => {
                    dbc.warnings.push(Warning {
                        line,
                        what: WarningKind::UnknownStatement {
                            keyword: other.chars().take(40).collect(),
                        },
                    });
                    c.skip_statement();
                }
            }
        }
        // Definitions first, so that values can be read through them.
        deferred.sort_by_key(|d| match d.keyword {
            "BA_DEF_" => 0,
            "BA_DEF_DEF_" => 1,
            _ => 2,
        });
        for d in &deferred {
            dbc.apply(d)?;
        }
        dbc.finish()?;
        dbc.warnings.sort_by_key(|w| w.line);
        Ok(dbc)
    }

    fn add_message(&mut self, m: Message) -> Result<(), DbcError> {
        let key = m.id | if m.extended { EXTENDED_FLAG } else { 0 };
        if let Some(&k) = self.by_id.get(&key) {
            let first = &self.messages[k];
            return Err(err(
                m.line,
                DbcErrorKind::DuplicateMessageId {
                    message: m.name,
                    id: m.id,
                    first: first.name.clone(),
                    first_line: first.line,
                },
            ));
        }
        if let Some(&k) = self.by_name.get(&m.name) {
            return Err(err(
                m.line,
                DbcErrorKind::DuplicateMessageName {
                    message: m.name,
                    first_line: self.messages[k].line,
                },
            ));
        }
        self.by_id.insert(key, self.messages.len());
        self.by_name.insert(m.name.clone(), self.messages.len());
        self.messages.push(m);
        Ok(())
    }

    fn message_by_dbc_id(&self, dbc_id: u32) -> Option<usize> {
        self.by_id.get(&dbc_id).copied()
    }

    fn warn_unknown(&mut self, line: usize, statement: &str, target: String) {
        self.warnings.push(Warning {
            line,
            what: WarningKind::UnknownTarget {
                statement: statement.to_string(),
                target,
            },
        });
    }

    /// The message and signal index of `<id> <signal>` tokens.
    fn target(&self, id: &str, sig: &str) -> Option<(usize, usize)> {
        let m = self.message_by_dbc_id(id.parse().ok()?)?;
        let s = self.messages[m]
            .signals
            .iter()
            .position(|s| s.name == sig)?;
        Some((m, s))
    }

    fn apply(&mut self, d: &Deferred) -> Result<(), DbcError> {
        let line = d.line;
        let t = &d.toks;
        let word = |k: usize| match t.get(k).map(|t| &t.kind) {
            Some(Kind::Word(w)) => Some(*w),
            _ => None,
        };
        let string = |k: usize| match t.get(k).map(|t| &t.kind) {
            Some(Kind::Str(s)) => Some(s.clone()),
            _ => None,
        };
        let expected = |k: usize, what: &'static str| {
            err(
                t.get(k).map_or(line, |t| t.line),
                DbcErrorKind::Expected {
                    expected: what,
                    found: t
                        .get(k)
                        .map_or("the end of the statement".into(), |t| t.describe()),
                },
            )
        };
        match d.keyword {
            "CM_" => match (word(0), t.len()) {
                (None, _) => self.comment = string(0),
                (Some("BU_"), _) => {
                    let (n, s) = (word(1).ok_or(expected(1, "a node"))?, string(2));
                    let s = s.ok_or(expected(2, "the comment string"))?;
                    self.node_comments.insert(n.to_string(), s);
                }
                (Some("BO_"), _) => {
                    let id = word(1).ok_or(expected(1, "a message id"))?;
                    let s = string(2).ok_or(expected(2, "the comment string"))?;
                    match id.parse().ok().and_then(|id| self.message_by_dbc_id(id)) {
                        Some(m) => self.messages[m].comment = Some(s),
                        None => self.warn_unknown(line, "CM_ BO_", id.to_string()),
                    }
                }
                (Some("SG_"), _) => {
                    let id = word(1).ok_or(expected(1, "a message id"))?;
                    let sig = word(2).ok_or(expected(2, "a signal name"))?;
                    let s = string(3).ok_or(expected(3, "the comment string"))?;
                    match self.target(id, sig) {
                        Some((m, k)) => self.messages[m].signals[k].comment = Some(s),
                        None => self.warn_unknown(line, "CM_ SG_", format!("{id} {sig}")),
                    }
                }
                (Some(_), _) => {} // EV_ and others: not kept
            },
            "BA_DEF_" => {
                let (object, k) = match word(0) {
                    Some(o) => (o.to_string(), 1),
                    None => (String::new(), 0),
                };
                let name = string(k).ok_or(expected(k, "the attribute name"))?;
                let ty = word(k + 1).ok_or(expected(k + 1, "INT, HEX, FLOAT, STRING or ENUM"))?;
                let range = |what| -> Result<(f64, f64), DbcError> {
                    let lo = word(k + 2).map_or(Ok(0.0), |w| num(w, what, line))?;
                    let hi = word(k + 3).map_or(Ok(0.0), |w| num(w, what, line))?;
                    Ok((lo, hi))
                };
                let kind = match ty {
                    "INT" => {
                        let (min, max) = range("INT range")?;
                        AttrKind::Int { min, max }
                    }
                    "HEX" => {
                        let (min, max) = range("HEX range")?;
                        AttrKind::Hex { min, max }
                    }
                    "FLOAT" => {
                        let (min, max) = range("FLOAT range")?;
                        AttrKind::Float { min, max }
                    }
                    "STRING" => AttrKind::String,
                    "ENUM" => AttrKind::Enum(
                        t[k + 2..]
                            .iter()
                            .filter_map(|t| match &t.kind {
                                Kind::Str(s) => Some(s.clone()),
                                _ => None,
                            })
                            .collect(),
                    ),
                    _ => return Err(expected(k + 1, "INT, HEX, FLOAT, STRING or ENUM")),
                };
                self.attribute_defs.insert(
                    name,
                    AttributeDef {
                        object,
                        kind,
                        default: None,
                    },
                );
            }
            "BA_DEF_DEF_" => {
                let name = string(0).ok_or(expected(0, "the attribute name"))?;
                let v = self.attr_value(&name, t.get(1), line)?;
                match self.attribute_defs.get_mut(&name) {
                    Some(def) => def.default = Some(v),
                    None => self.warnings.push(Warning {
                        line,
                        what: WarningKind::UndefinedAttribute {
                            statement: "BA_DEF_DEF_".into(),
                            name,
                        },
                    }),
                }
            }
            "BA_" => {
                let name = string(0).ok_or(expected(0, "the attribute name"))?;
                if !self.attribute_defs.contains_key(&name) {
                    self.warnings.push(Warning {
                        line,
                        what: WarningKind::UndefinedAttribute {
                            statement: "BA_".into(),
                            name: name.clone(),
                        },
                    });
                }
                match word(1) {
                    Some("BO_") => {
                        let id = word(2).ok_or(expected(2, "a message id"))?;
                        let v = self.attr_value(&name, t.get(3), line)?;
                        match id.parse().ok().and_then(|id| self.message_by_dbc_id(id)) {
                            Some(m) => {
                                self.messages[m].attributes.insert(name, v);
                            }
                            None => self.warn_unknown(line, "BA_ BO_", id.to_string()),
                        }
                    }
                    Some("SG_") => {
                        let id = word(2).ok_or(expected(2, "a message id"))?;
                        let sig = word(3).ok_or(expected(3, "a signal name"))?;
                        let v = self.attr_value(&name, t.get(4), line)?;
                        match self.target(id, sig) {
                            Some((m, k)) => {
                                self.messages[m].signals[k].attributes.insert(name, v);
                            }
                            None => self.warn_unknown(line, "BA_ SG_", format!("{id} {sig}")),
                        }
                    }
                    Some("BU_") | Some("EV_") => {}
                    _ => {
                        let v = self.attr_value(&name, t.get(1), line)?;
                        self.attributes.insert(name, v);
                    }
                }
            }
            "VAL_TABLE_" => {
                let name = word(0).ok_or(expected(0, "the table name"))?;
                let values = value_pairs(&t[1..], line)?;
                self.value_tables.insert(name.to_string(), values);
            }
            "VAL_" => {
                let id = word(0).ok_or(expected(0, "a message id"))?;
                if id.parse::<u32>().is_err() {
                    return Ok(()); // an environment variable's values
                }
                let sig = word(1).ok_or(expected(1, "a signal name"))?;
                let values = value_pairs(&t[2..], line)?;
                match self.target(id, sig) {
                    Some((m, k)) => self.messages[m].signals[k].values = values,
                    None => self.warn_unknown(line, "VAL_", format!("{id} {sig}")),
                }
            }
            "SIG_VALTYPE_" => {
                let id = word(0).ok_or(expected(0, "a message id"))?;
                let sig = word(1).ok_or(expected(1, "a signal name"))?;
                let k = if t.get(2).is_some_and(|t| t.kind == Kind::Punct(':')) {
                    3
                } else {
                    2
                };
                let v = word(k).ok_or(expected(k, "0, 1 or 2"))?;
                let vt = match v {
                    "0" => ValueType::Integer,
                    "1" => ValueType::Float32,
                    "2" => ValueType::Float64,
                    _ => {
                        return Err(err(
                            line,
                            DbcErrorKind::BadValtype {
                                value: v.to_string(),
                            },
                        ))
                    }
                };
                let Some((m, s)) = self.target(id, sig) else {
                    return Err(err(
                        line,
                        DbcErrorKind::UnknownValtypeTarget {
                            target: format!("{id} {sig}"),
                        },
                    ));
                };
                let s = &mut self.messages[m].signals[s];
                let want = match vt {
                    ValueType::Integer => s.length,
                    ValueType::Float32 => 32,
                    ValueType::Float64 => 64,
                };
                if s.length != want {
                    return Err(err(
                        line,
                        DbcErrorKind::FloatLength {
                            signal: s.name.clone(),
                            value_type: vt,
                            want,
                            length: s.length,
                        },
                    ));
                }
                s.value_type = vt;
            }
            _ => {}
        }
        Ok(())
    }

    fn attr_value(&self, name: &str, t: Option<&Tok>, line: usize) -> Result<AttrValue, DbcError> {
        match t.map(|t| &t.kind) {
            Some(Kind::Str(s)) => Ok(AttrValue::Text(s.clone())),
            Some(Kind::Word(w)) => Ok(AttrValue::Number(num(w, "attribute value", line)?)),
            _ => Err(err(
                line,
                DbcErrorKind::Expected {
                    expected: "an attribute value",
                    found: t.map_or(format!("nothing for {name}"), |t| t.describe()),
                },
            )),
        }
    }

    /// An attribute of a message: its own value or the definition's default.
    fn message_attr(&self, m: &Message, name: &str) -> Option<AttrValue> {
        m.attributes
            .get(name)
            .or_else(|| self.attribute_defs.get(name)?.default.as_ref())
            .cloned()
    }

    fn finish(&mut self) -> Result<(), DbcError> {
        for k in 0..self.messages.len() {
            let m = &self.messages[k];
            let cycle = self.message_attr(m, "GenMsgCycleTime");
            let format = self.message_attr(m, "VFrameFormat").map(|v| match v {
                AttrValue::Text(s) => s,
                AttrValue::Number(n) => match self.attribute_defs.get("VFrameFormat") {
                    Some(AttributeDef {
                        kind: AttrKind::Enum(names),
                        ..
                    }) if n >= 0.0 => names.get(n as usize).cloned().unwrap_or_default(),
                    _ if n == 14.0 => "StandardCAN_FD".into(),
                    _ if n == 15.0 => "ExtendedCAN_FD".into(),
                    _ => String::new(),
                },
            });
            let mut warning = None;
            let m = &mut self.messages[k];
            match cycle {
                Some(AttrValue::Number(ms)) if ms > 0.0 => m.cycle_time_s = Some(ms / 1e3),
                Some(AttrValue::Number(ms)) if ms < 0.0 => {
                    warning = Some(Warning {
                        line: m.line,
                        what: WarningKind::BadCycleTime {
                            message: m.name.clone(),
                            ms,
                        },
                    })
                }
                _ => {}
            }
            if format.is_some_and(|f| f.ends_with("CAN_FD")) {
                m.fd = true;
            }
            check_mux(m)?;
            let mut w = overlaps(m);
            w.extend(warning);
            self.warnings.extend(w);
        }
        Ok(())
    }

    // ------------------------------------------------------------ lookups

    /// A message by name.
    pub fn message(&self, name: &str) -> Option<&Message> {
        self.by_name.get(name).map(|&k| &self.messages[k])
    }

    /// A message by CAN id and format.
    pub fn message_by_id(&self, id: u32, extended: bool) -> Option<&Message> {
        self.message_by_dbc_id(id | if extended { EXTENDED_FLAG } else { 0 })
            .map(|k| &self.messages[k])
    }

    /// `"Message.Signal"` resolved once for decoding.
    pub fn signal(&self, path: &str) -> Result<SignalRef, LookupError> {
        let Some((m, s)) = path.split_once('.') else {
            return Err(LookupError::BadName(path.to_string()));
        };
        self.signal_of(m, s)
    }

    /// A signal of a message, resolved once for decoding.
    pub fn signal_of(&self, message: &str, signal: &str) -> Result<SignalRef, LookupError> {
        let &mi = self
            .by_name
            .get(message)
            .ok_or_else(|| LookupError::NoMessage(message.to_string()))?;
        let m = &self.messages[mi];
        let si = m
            .signals
            .iter()
            .position(|s| s.name == signal)
            .ok_or_else(|| LookupError::NoSignal {
                message: message.to_string(),
                signal: signal.to_string(),
            })?;
        Ok(signal_ref(mi, m, si))
    }

    /// A message with all its signals resolved for decoding.
    pub fn message_ref(&self, name: &str) -> Result<MessageRef, LookupError> {
        let &mi = self
            .by_name
            .get(name)
            .ok_or_else(|| LookupError::NoMessage(name.to_string()))?;
        let m = &self.messages[mi];
        Ok(MessageRef {
            message: mi,
            id: m.id,
            extended: m.extended,
            fd: m.fd,
            length: m.length,
            multiplexor: multiplexor(m),
            signals: (0..m.signals.len()).map(|k| signal_ref(mi, m, k)).collect(),
        })
    }
}

impl Signal {
    /// The signal's bits (checked when parsed).
    pub fn field(&self) -> BitField {
        self.field
    }

    /// What decoding needs.
    pub fn codec(&self) -> SignalCodec {
        SignalCodec {
            field: self.field(),
            signed: self.signed,
            value_type: self.value_type,
            factor: self.factor,
            offset: self.offset,
        }
    }

    /// The name of a raw value (`VAL_`).
    pub fn value_name(&self, raw: i64) -> Option<&str> {
        self.values
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, n)| n.as_str())
    }
}

fn multiplexor(m: &Message) -> Option<BitField> {
    m.signals
        .iter()
        .find(|s| s.mux == Mux::Multiplexor)
        .map(Signal::field)
}

fn signal_ref(mi: usize, m: &Message, si: usize) -> SignalRef {
    let s = &m.signals[si];
    SignalRef {
        message: mi,
        signal: si,
        id: m.id,
        extended: m.extended,
        codec: s.codec(),
        mux: match (s.mux, multiplexor(m)) {
            (Mux::Multiplexed(value), Some(selector)) => Some(MuxCondition { selector, value }),
            _ => None,
        },
    }
}

fn value_pairs(t: &[Tok], line: usize) -> Result<Vec<(i64, String)>, DbcError> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < t.len() {
        let v = match &t[k].kind {
            Kind::Word(w) => int_i64(w, "value", t[k].line)?,
            _ => {
                return Err(err(
                    t[k].line,
                    DbcErrorKind::Expected {
                        expected: "a raw value",
                        found: t[k].describe(),
                    },
                ))
            }
        };
        let name = match t.get(k + 1).map(|t| &t.kind) {
            Some(Kind::Str(s)) => s.clone(),
            _ => {
                return Err(err(
                    t.get(k + 1).map_or(line, |t| t.line),
                    DbcErrorKind::Expected {
                        expected: "the value's name string",
                        found: t
                            .get(k + 1)
                            .map_or("the end of the statement".into(), |t| t.describe()),
                    },
                ))
            }
        };
        out.push((v, name));
        k += 2;
    }
    Ok(out)
}

fn parse_message(c: &mut Cursor, line: usize) -> Result<Message, DbcError> {
    let id_text = c.word_on_line(line, "a message id")?;
    let raw = int_u32(id_text, "message id", line)?;
    let name = c.word_on_line(line, "a message name")?;
    c.punct_on_line(line, ':', "':' after the message name")?;
    let len_text = c.word_on_line(line, "the message length")?;
    let length: u64 = len_text.parse().map_err(|_| {
        err(
            line,
            DbcErrorKind::BadNumber {
                what: "message length",
                text: len_text.to_string(),
            },
        )
    })?;
    let sender = c.on_line(line).map_or(String::new(), |t| match t.kind {
        Kind::Word(w) => w.to_string(),
        _ => String::new(),
    });
    while c.on_line(line).is_some() {}
    let extended = raw & EXTENDED_FLAG != 0;
    let id = raw & !EXTENDED_FLAG;
    if name != "VECTOR__INDEPENDENT_SIG_MSG" {
        if extended && id > 0x1FFF_FFFF {
            return Err(err(
                line,
                DbcErrorKind::BadId {
                    id: raw,
                    reason: "an extended id has 29 bits",
                },
            ));
        }
        if !extended && id > 0x7FF {
            return Err(err(
                line,
                DbcErrorKind::BadId {
                    id: raw,
                    reason: "a standard id has 11 bits (set bit 31 for an extended id)",
                },
            ));
        }
        if !FD_LENGTHS.iter().any(|&l| l as u64 == length) {
            return Err(err(
                line,
                DbcErrorKind::BadLength {
                    message: name.to_string(),
                    length,
                },
            ));
        }
    }
    Ok(Message {
        id,
        extended,
        name: name.to_string(),
        length: length.min(64) as usize,
        sender,
        signals: Vec::new(),
        fd: length > 8,
        cycle_time_s: None,
        comment: None,
        attributes: BTreeMap::new(),
        line,
    })
}

fn parse_signal(c: &mut Cursor, line: usize) -> Result<Signal, DbcError> {
    let name = c.word_on_line(line, "a signal name")?.to_string();
    let mux = match c.on_line(line) {
        Some(Tok {
            kind: Kind::Punct(':'),
            ..
        }) => Mux::Plain,
        Some(Tok {
            kind: Kind::Word(w),
            ..
        }) => {
            let mux = if w == "M" {
                Mux::Multiplexor
            } else if let Some(k) = w.strip_prefix('m') {
                if k.ends_with('M') {
                    return Err(err(
                        line,
                        DbcErrorKind::ExtendedMux {
                            signal: name,
                            mux: w.to_string(),
                        },
                    ));
                }
                match k.parse::<u64>() {
                    Ok(v) => Mux::Multiplexed(v),
                    Err(_) => {
                        return Err(err(
                            line,
                            DbcErrorKind::BadMux {
                                signal: name,
                                mux: w.to_string(),
                            },
                        ))
                    }
                }
            } else {
                return Err(err(
                    line,
                    DbcErrorKind::BadMux {
                        signal: name,
                        mux: w.to_string(),
                    },
                ));
            };
            c.punct_on_line(line, ':', "':' after the signal name")?;
            mux
        }
        Some(t) => {
            return Err(err(
                line,
                DbcErrorKind::Expected {
                    expected: "':' after the signal name",
                    found: t.describe(),
                },
            ))
        }
        None => {
            return Err(err(
                line,
                DbcErrorKind::Expected {
                    expected: "':' after the signal name",
                    found: "the end of the line".into(),
                },
            ))
        }
    };
    let start_bit = int_u32(c.word_on_line(line, "the start bit")?, "start bit", line)?;
    c.punct_on_line(line, '|', "'|' between start bit and length")?;
    let length = int_u32(
        c.word_on_line(line, "the signal length")?,
        "signal length",
        line,
    )?;
    c.punct_on_line(line, '@', "'@' before the byte order")?;
    let mut os = c
        .word_on_line(line, "the byte order and sign (1+, 1-, 0+, 0-)")?
        .to_string();
    if os.len() == 1 {
        os.push_str(c.word_on_line(line, "the sign (+ or -)")?);
    }
    let (byte_order, signed) = match os.as_str() {
        "1+" => (ByteOrder::Intel, false),
        "1-" => (ByteOrder::Intel, true),
        "0+" => (ByteOrder::Motorola, false),
        "0-" => (ByteOrder::Motorola, true),
        _ => {
            return Err(err(
                line,
                DbcErrorKind::Expected {
                    expected: "the byte order and sign (1+, 1-, 0+, 0-)",
                    found: format!("{os:?}"),
                },
            ))
        }
    };
    c.punct_on_line(line, '(', "'(' before the factor")?;
    let factor = num(c.word_on_line(line, "the factor")?, "factor", line)?;
    c.punct_on_line(line, ',', "',' between factor and offset")?;
    let offset = num(c.word_on_line(line, "the offset")?, "offset", line)?;
    c.punct_on_line(line, ')', "')' after the offset")?;
    c.punct_on_line(line, '[', "'[' before the minimum")?;
    let min = num(c.word_on_line(line, "the minimum")?, "minimum", line)?;
    c.punct_on_line(line, '|', "'|' between minimum and maximum")?;
    let max = num(c.word_on_line(line, "the maximum")?, "maximum", line)?;
    c.punct_on_line(line, ']', "']' after the maximum")?;
    let unit = match c.on_line(line) {
        Some(Tok {
            kind: Kind::Str(s), ..
        }) => s,
        t => {
            return Err(err(
                line,
                DbcErrorKind::Expected {
                    expected: "the unit string",
                    found: t.map_or("the end of the line".into(), |t| t.describe()),
                },
            ))
        }
    };
    let mut receivers = Vec::new();
    while let Some(t) = c.on_line(line) {
        if let Kind::Word(w) = t.kind {
            receivers.push(w.to_string());
        }
    }
    if factor == 0.0 {
        return Err(err(line, DbcErrorKind::ZeroFactor { signal: name }));
    }
    let field = match BitField::new(start_bit, length, byte_order) {
        Ok(f) => f,
        Err(source) => {
            return Err(err(
                line,
                DbcErrorKind::BadField {
                    signal: name,
                    source,
                },
            ))
        }
    };
    Ok(Signal {
        name,
        start_bit,
        length,
        byte_order,
        signed,
        value_type: ValueType::Integer,
        factor,
        offset,
        min,
        max,
        unit,
        receivers,
        mux,
        values: Vec::new(),
        comment: None,
        attributes: BTreeMap::new(),
        line,
        field,
    })
}

fn add_signal(m: &mut Message, s: Signal) -> Result<(), DbcError> {
    let needed = s.field().bytes_needed();
    if needed > m.length {
        return Err(err(
            s.line,
            DbcErrorKind::SignalBeyondMessage {
                message: m.name.clone(),
                signal: s.name,
                needed,
                length: m.length,
            },
        ));
    }
    if m.signals.iter().any(|o| o.name == s.name) {
        return Err(err(
            s.line,
            DbcErrorKind::DuplicateSignal {
                message: m.name.clone(),
                signal: s.name,
            },
        ));
    }
    m.signals.push(s);
    Ok(())
}

fn check_mux(m: &Message) -> Result<(), DbcError> {
    let mut muxer: Option<&Signal> = None;
    for s in &m.signals {
        if s.mux == Mux::Multiplexor {
            if let Some(first) = muxer {
                return Err(err(
                    s.line,
                    DbcErrorKind::TwoMultiplexors {
                        message: m.name.clone(),
                        first: first.name.clone(),
                        second: s.name.clone(),
                    },
                ));
            }
            muxer = Some(s);
        }
    }
    if muxer.is_none() {
        if let Some(s) = m
            .signals
            .iter()
            .find(|s| matches!(s.mux, Mux::Multiplexed(_)))
        {
            let value = match s.mux {
                Mux::Multiplexed(v) => v,
                _ => 0,
            };
            return Err(err(
                s.line,
                DbcErrorKind::MultiplexedWithoutMultiplexor {
                    message: m.name.clone(),
                    signal: s.name.clone(),
                    value,
                },
            ));
        }
    }
    Ok(())
}

/// Signals that can be in one frame together and share bits.
fn overlaps(m: &Message) -> Vec<Warning> {
    let prints: Vec<[u8; 64]> = m.signals.iter().map(|s| s.field().footprint()).collect();
    let mut out = Vec::new();
    for a in 0..m.signals.len() {
        for b in a + 1..m.signals.len() {
            let (sa, sb) = (&m.signals[a], &m.signals[b]);
            if let (Mux::Multiplexed(x), Mux::Multiplexed(y)) = (sa.mux, sb.mux) {
                if x != y {
                    continue;
                }
            }
            if prints[a].iter().zip(&prints[b]).any(|(x, y)| x & y != 0) {
                out.push(Warning {
                    line: sb.line,
                    what: WarningKind::Overlap {
                        message: m.name.clone(),
                        a: sa.name.clone(),
                        b: sb.name.clone(),
                    },
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "VERSION \"x\"\n\nNS_ :\n\tCM_\n\tBA_\n\nBS_:\nBU_: A B\n\
BO_ 100 M1: 8 A\n SG_ S : 7|16@0- (0.5,1) [-10|10] \"V\" B,A\n SG_ T : 16|8@1+ (1,0) [0|0] \"\" B\n\n\
CM_ BO_ 100 \"one\nmessage\";\nVAL_ 100 T 0 \"off\" 1 \"on\" ;\n";

    #[test]
    fn reads_a_small_file() {
        let d = Dbc::parse(SMALL).unwrap();
        assert_eq!(d.version, "x");
        assert_eq!(d.nodes, ["A", "B"]);
        let m = d.message("M1").unwrap();
        assert_eq!((m.id, m.extended, m.length, m.fd), (100, false, 8, false));
        assert_eq!(m.comment.as_deref(), Some("one\nmessage"));
        let s = &m.signals[0];
        assert_eq!(
            (s.start_bit, s.length, s.byte_order, s.signed),
            (7, 16, ByteOrder::Motorola, true)
        );
        assert_eq!((s.factor, s.offset, s.min, s.max), (0.5, 1.0, -10.0, 10.0));
        assert_eq!(s.receivers, ["B", "A"]);
        assert_eq!(m.signals[1].value_name(1), Some("on"));
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
        let r = d.signal("M1.S").unwrap();
        assert_eq!(r.decode(&[0xFF, 0xFE, 0, 0, 0, 0, 0, 0]), Ok(1.0 - 1.0));
        assert_eq!(
            d.signal("M1.X"),
            Err(LookupError::NoSignal {
                message: "M1".into(),
                signal: "X".into()
            })
        );
        assert_eq!(d.signal("M1"), Err(LookupError::BadName("M1".into())));
    }

    #[test]
    fn cycle_times_and_frame_formats() {
        let t = "BO_ 1 A: 8 X\nBO_ 2 B: 8 X\nBO_ 3 C: 8 X\nBO_ 2147483652 D: 8 X\n\
BA_DEF_ BO_ \"GenMsgCycleTime\" FLOAT 0 1000;\nBA_DEF_DEF_ \"GenMsgCycleTime\" 20;\n\
BA_ \"GenMsgCycleTime\" BO_ 2 0;\nBA_ \"GenMsgCycleTime\" BO_ 3 0.5;\n\
BA_ \"VFrameFormat\" BO_ 2 \"StandardCAN_FD\";\nBA_ \"VFrameFormat\" BO_ 2147483652 15;\n";
        let d = Dbc::parse(t).unwrap();
        let c: Vec<Option<f64>> = d.messages.iter().map(|m| m.cycle_time_s).collect();
        // the default applies; 0 is an event message; FLOAT ms → s
        assert_eq!(c, [Some(0.02), None, Some(0.0005), Some(0.02)]);
        let fd: Vec<bool> = d.messages.iter().map(|m| m.fd).collect();
        // a string value, and 15 without a VFrameFormat definition (warned)
        assert_eq!(fd, [false, true, false, true]);
        assert_eq!(d.message_by_id(4, true).map(|m| m.name.as_str()), Some("D"));
        assert_eq!(d.warnings.len(), 2, "{:?}", d.warnings);
    }

    #[test]
    fn overlap_is_a_warning() {
        let t = "BO_ 1 M: 8 A\n SG_ S : 0|16@1+ (1,0) [0|0] \"\" B\n SG_ T : 15|8@1+ (1,0) [0|0] \"\" B\n";
        let d = Dbc::parse(t).unwrap();
        assert_eq!(d.warnings.len(), 1);
        assert_eq!(d.warnings[0].line, 3);
        assert!(matches!(d.warnings[0].what, WarningKind::Overlap { .. }));
    }
}
