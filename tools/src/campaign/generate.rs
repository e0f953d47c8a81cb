//! The files of one run: the rig file with the set's values put in by dotted path, and
//! the scenario (the base scenario's `[scenario]`, `[initial]` and `[drive]`, the
//! campaign's sequence as its steps).

use super::spec::{AfterDrop, Campaign, RunPlan};
use amb_controller::{BearingAxis, DropPattern};

/// Put `value` at `path` (`a.b.0.c`) into `doc`; the key must exist (a typo in a
/// campaign must not pass as a new, unused key).
pub fn set_path(doc: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), String> {
    let mut cur = doc;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, p) in parts.iter().enumerate() {
        let at = parts[..=i].join(".");
        let next = match cur {
            toml::Value::Table(t) => t.get_mut(*p),
            toml::Value::Array(a) => match p.parse::<usize>() {
                Ok(k) => a.get_mut(k),
                Err(_) => return Err(format!("`{at}`: `{p}` is not an index into the array")),
            },
            _ => {
                return Err(format!(
                    "`{at}`: `{}` is a value, not a table",
                    parts[..i].join(".")
                ))
            }
        };
        let Some(n) = next else {
            return Err(format!("`{at}`: no such key in the rig file"));
        };
        cur = n;
    }
    if std::mem::discriminant(cur) != std::mem::discriminant(&value)
        && !matches!(
            (&*cur, &value),
            (toml::Value::Float(_), toml::Value::Integer(_))
                | (toml::Value::Integer(_), toml::Value::Float(_))
        )
    {
        return Err(format!(
            "`{path}`: the rig has a {}, the set gives a {}",
            cur.type_str(),
            value.type_str()
        ));
    }
    *cur = match (&*cur, value) {
        (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
        (_, v) => v,
    };
    Ok(())
}

/// Flatten a set's `[sets.rig]` table into (dotted path, value) pairs: a key may itself
/// be dotted (`"backup_bearings.0.friction" = 0.1`) or nested.
fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let p = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flatten(&p, inner, out),
            other => out.push((p, other.clone())),
        }
    }
}

/// The rig file text of a run.
pub fn rig_text(c: &Campaign, base: &str, run: &RunPlan) -> Result<String, String> {
    let set = &c.file.sets[run.set];
    let mut doc: toml::Value =
        toml::from_str(base).map_err(|e| format!("{}: {e}", c.rig_path.display()))?;
    let mut pairs = Vec::new();
    flatten("", &set.rig, &mut pairs);
    for (path, v) in pairs {
        set_path(&mut doc, &path, v)
            .map_err(|e| format!("{}: sets `{}`: {e}", c.path.display(), set.name))?;
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}

fn pattern_toml(p: DropPattern) -> String {
    let ax = |a: BearingAxis| match a {
        BearingAxis::X => "x",
        BearingAxis::Y => "y",
    };
    match p {
        DropPattern::AllAxes => r#"{ kind = "all-axes" }"#.into(),
        DropPattern::OneAxisBothAmbs { axis } => {
            format!(
                r#"{{ kind = "one-axis-both-ambs", axis = "{}" }}"#,
                ax(axis)
            )
        }
        DropPattern::OneAmb { amb } => format!(r#"{{ kind = "one-amb", amb = {amb} }}"#),
        DropPattern::OneAxisOneAmb { amb, axis } => format!(
            r#"{{ kind = "one-axis-one-amb", amb = {amb}, axis = "{}" }}"#,
            ax(axis)
        ),
    }
}

/// The scenario text of a run.
pub fn scenario_text(c: &Campaign, base: &str, run: &RunPlan) -> Result<String, String> {
    let sp = c.scenario_path.display();
    let mut doc: toml::Table = toml::from_str(base).map_err(|e| format!("{sp}: {e}"))?;
    doc.remove("steps");
    if let Some(toml::Value::Table(s)) = doc.get_mut("scenario") {
        s.insert("name".into(), toml::Value::String(run.id.clone()));
        s.insert(
            "description".into(),
            toml::Value::String(format!("campaign {} run {}", c.file.campaign.name, run.id)),
        );
        s.insert("on_refusal".into(), toml::Value::String("stop".into()));
        if let Some(seed) = run.seed {
            s.insert("seed".into(), toml::Value::Integer(seed as i64));
        }
    } else {
        return Err(format!("{sp}: no [scenario] table"));
    }
    if let Some(p) = c.file.sets[run.set].initial_position_m {
        let t = doc
            .entry("initial")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = t {
            t.insert(
                "position_m".into(),
                toml::Value::Array(vec![toml::Value::Float(p[0]), toml::Value::Float(p[1])]),
            );
        }
    }
    let mut text = toml::to_string(&doc).map_err(|e| e.to_string())?;
    let q = &c.file.sequence;
    let at_speed = run.speed_rpm * (1.0 - q.speed_tolerance);
    text.push_str(&format!(
        r#"
[[steps]]
at = {{ time_s = 0.05 }}
do = "arm"
[[steps]]
do = "levitate"
[[steps]]
at = {{ state = "levitated", after_s = {settle:?} }}
do = "spin"
speed_rpm = {rpm:?}
[[steps]]
at = {{ speed_above_rpm = {at_speed:?}, after_s = {hold:?} }}
do = "drop"
pattern = {pattern}
"#,
        settle = q.settle_s,
        rpm = run.speed_rpm,
        hold = q.hold_s,
        pattern = pattern_toml(q.pattern),
    ));
    match q.after_drop {
        AfterDrop::Brake => {
            text.push_str("[[steps]]\ndo = \"brake\"\n");
            if let Some(t) = q.seconds_to_rest {
                text.push_str(&format!("seconds_to_rest = {t:?}\n"));
            }
        }
        AfterDrop::Coast => text.push_str("[[steps]]\ndo = \"coast\"\n"),
    }
    match q.end_after_drop_s {
        Some(t) => text.push_str(&format!(
            "[[steps]]\nat = {{ state = \"dropped\", after_s = {t:?} }}\ndo = \"end\"\n"
        )),
        None => text.push_str(
            "[[steps]]\nat = { state = \"landed\", speed_below_rpm = 10.0 }\ndo = \"end\"\n",
        ),
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dotted_paths_replace_existing_values_only() {
        let mut d: toml::Value =
            toml::from_str("[a]\nx = 1.0\n[[b]]\ny = 2\n[[b]]\ny = 3\n").unwrap();
        set_path(&mut d, "a.x", toml::Value::Integer(5)).unwrap();
        set_path(&mut d, "b.1.y", toml::Value::Integer(7)).unwrap();
        assert_eq!(d["a"]["x"].as_float(), Some(5.0));
        assert_eq!(d["b"][1]["y"].as_integer(), Some(7));
        for (p, word) in [
            ("a.z", "no such key"),
            ("b.x.y", "not an index"),
            ("b.5.y", "no such key"),
            ("a.x.q", "is a value"),
        ] {
            let e = set_path(&mut d, p, toml::Value::Integer(1)).unwrap_err();
            assert!(e.contains(word), "{p}: {e}");
        }
        let e = set_path(&mut d, "a.x", toml::Value::String("s".into())).unwrap_err();
        assert!(e.contains("float"), "{e}");
    }
}
