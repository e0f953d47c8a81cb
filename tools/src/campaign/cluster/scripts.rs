//! The two batch scripts of a submission, `slurm/array.sbatch` (one array task per
//! shard) and `slurm/merge.sbatch` (the merge after them), written to be read and
//! re-submitted by hand: every path absolute, every option a `#SBATCH` line.

use super::Submission;
use std::path::Path;

/// A path or word for a shell command line, single-quoted.
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn q(p: &Path) -> String {
    quote(&p.display().to_string())
}

fn common(s: &Submission, out: &mut String) {
    if let Some(p) = &s.options.partition {
        out.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &s.options.time {
        out.push_str(&format!("#SBATCH --time={t}\n"));
    }
}

fn submitted_with(s: &Submission) -> String {
    if s.options.sbatch_args.is_empty() {
        String::new()
    } else {
        format!(
            "# `amb campaign submit` passed these to sbatch as well: {}\n",
            s.options
                .sbatch_args
                .iter()
                .map(|a| quote(a))
                .collect::<Vec<_>>()
                .join(" ")
        )
    }
}

/// `slurm/array.sbatch`.
pub fn array(s: &Submission) -> String {
    let o = &s.options;
    let script = s.out.join("slurm").join("array.sbatch");
    let merge = s.out.join("slurm").join("merge.sbatch");
    let mut t = format!(
        "#!/bin/bash\n\
         # amb-hil campaign `{name}` on Slurm: one array task per shard ({n} shards of its {runs} runs;\n\
         # run k is in shard k mod {n} + 1). Written by `amb campaign submit` (amb {ver}).\n\
         # Re-submit by hand (a task keeps the runs its shard already finished):\n\
         #   sbatch {script}                 every shard\n\
         #   sbatch --array=2 {script}       shard 2 only\n\
         # and then the merge: sbatch --dependency=afterok:<array job id> {merge}\n\
         # {out} must be on a filesystem every compute node sees.\n\
         {extra}\
         #SBATCH --job-name=amb-{name}\n\
         #SBATCH --array=1-{n}\n\
         #SBATCH --output={logs}/array-%A_%a.out\n\
         #SBATCH --cpus-per-task={cpus}\n",
        name = s.campaign,
        n = s.shards,
        runs = s.runs,
        ver = env!("CARGO_PKG_VERSION"),
        script = q(&script),
        merge = q(&merge),
        out = s.out.display(),
        extra = submitted_with(s),
        logs = s.out.join("slurm").join("logs").display(),
        cpus = o.cpus_per_task,
    );
    common(s, &mut t);
    t.push_str(&format!(
        "set -u\n\
         # A failed run is recorded in the shard's summary for the merge to report; the task\n\
         # fails only when its shard cannot finish (bad input, interrupted, out of time).\n\
         exec {exe} campaign {spec} \\\n  --out {shards}/\"$SLURM_ARRAY_TASK_ID\" \\\n  \
         --shard auto/{n} --resume --failed-runs-ok --jobs \"${{SLURM_CPUS_PER_TASK:-1}}\" \\\n  \
         --run-timeout {timeout} --record-compression {comp}\n",
        exe = q(&s.exe),
        spec = q(&s.spec),
        shards = q(&s.out.join("shards")),
        n = s.shards,
        timeout = o.run_timeout_s,
        comp = o.record_compression,
    ));
    t
}

/// `slurm/merge.sbatch`.
pub fn merge(s: &Submission) -> String {
    let mut t = format!(
        "#!/bin/bash\n\
         # The merge of campaign `{name}`'s {n} shards into {out}: summary.csv/json, points.csv.\n\
         # Written by `amb campaign submit`; it runs after every array task succeeded:\n\
         #   sbatch --dependency=afterok:<array job id> {script}\n\
         # It exits 1 when a run failed or is missing (the log names them).\n\
         {extra}\
         #SBATCH --job-name=amb-{name}-merge\n\
         #SBATCH --output={logs}/merge-%j.out\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --kill-on-invalid-dep=yes\n",
        name = s.campaign,
        n = s.shards,
        out = s.out.display(),
        script = q(&s.out.join("slurm").join("merge.sbatch")),
        extra = submitted_with(s),
        logs = s.out.join("slurm").join("logs").display(),
    );
    common(s, &mut t);
    t.push_str(&format!("set -u\nexec {} campaign merge", q(&s.exe)));
    for i in 1..=s.shards {
        t.push_str(&format!(" \\\n  {}", q(&s.shard_dir(i))));
    }
    t.push_str(&format!(" \\\n  --out {}\n", q(&s.out)));
    t
}
