//! `amb campaign`: a virtual drop-test campaign. Each run of the grid is a rig file and
//! a scenario (`generate`), run in-process (or as `amb plant` and `amb controller`
//! processes on a bus) with the drop recorder on, and analysed from its record
//! (`runner`); the campaign
//! writes a summary table (CSV, JSON) and an HTML report.
//!
//! | module | idea |
//! |---|---|
//! | [`spec`] | the campaign file and its grid of runs |
//! | [`generate`] | one run's rig file (values by dotted path) and scenario |
//! | [`plan`] | the runs of one invocation generated and checked before anything is written (what `--dry-run` shows), their disk estimate |
//! | [`out_dir`] | the output folder and which campaign owns it (`campaign.json`): no clobber without `--resume` / `--overwrite` |
//! | [`outcome`] | what a run gave and what an invocation did (the summary's rows), per-check verdicts |
//! | [`points`] | per point (set × speed × starting velocity) the distributions over its repeats; the ranking of the sets |
//! | [`runner`] | run one, run all (in-process or over a bus; jobs, resume, shard), the summary |
//! | [`shard`] | which runs one invocation takes (`--shard I/N`, `auto` from Slurm or Kubernetes) |
//! | [`provenance`] | what a summary was made from: the campaign's digest, the binary's |
//! | [`merge`] | the shards' summaries into one, refusing shards of another campaign, reporting what is missing |
//! | [`cluster`] | `amb campaign submit` / `status`: a Slurm job array and its merge, retries |
//! | [`report`] | the self-contained HTML report with its plots |

pub mod cluster;
pub mod generate;
pub mod merge;
pub mod out_dir;
pub mod outcome;
pub mod plan;
pub mod points;
pub mod provenance;
#[cfg(feature = "plots")]
pub mod report;
pub mod runner;
pub mod shard;
pub mod spec;
