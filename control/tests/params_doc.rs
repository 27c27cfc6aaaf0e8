//! control/src/params_doc.rs against what it describes: every parameter of
//! `ControllerParams` has one entry, every constant bound of an entry is the one
//! `validate` enforces (bracket for bracket), config/controller.toml's comments are the
//! entries', and the dashboard's generated table is current.
//! `PHRI_BLESS=1 cargo test -p phri-control --test params_doc` rewrites the dashboard's table.

use std::path::PathBuf;

use control::{ControllerParams, PARAM_DOCS, param_doc, toml_comment};
use serde_json::Value;

/// The dotted paths of the leaves: numbers, words and arrays; a tagged object (`kind`) is
/// one leaf.
fn leaves(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(map) if !map.contains_key("kind") => {
            for (k, v) in map {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(v, &path, out);
            }
        }
        _ => out.push(prefix.to_string()),
    }
}

#[test]
fn every_parameter_has_one_entry_and_every_entry_a_parameter() {
    let mut paths = Vec::new();
    leaves(
        &serde_json::to_value(ControllerParams::default()).unwrap(),
        "",
        &mut paths,
    );
    paths.retain(|p| p != "tank.switching");
    let mut documented: Vec<String> = PARAM_DOCS.iter().map(|d| d.path.to_string()).collect();
    paths.sort();
    documented.sort();
    assert_eq!(paths, documented);
}

/// `validate` of the defaults with `path` set to `value` (every element of an array): the
/// field its error names, if any (an array's without its index).
fn rejected_field(path: &str, value: f64) -> Option<&'static str> {
    let mut json = serde_json::to_value(ControllerParams::default()).unwrap();
    let (group, key) = path.split_once('.').unwrap();
    let slot = &mut json[group][key];
    *slot = match slot {
        Value::Array(a) => Value::Array(vec![Value::from(value); a.len()]),
        _ => Value::from(value),
    };
    let params: ControllerParams = serde_json::from_value(json).unwrap();
    params
        .validate()
        .err()
        .map(|e| e.field.split_once('[').map_or(e.field, |(f, _)| f))
}

#[test]
fn every_constant_bound_is_the_one_validation_enforces() {
    let mut probed = 0;
    for d in PARAM_DOCS
        .iter()
        .filter(|d| d.options.is_empty() && !d.unit.is_empty())
    {
        let range = d.range.trim_start_matches("each ");
        let open_lo = range.starts_with('(');
        let open_hi = range.ends_with(')') || range.contains(") and");
        // (bound, open, the way out): just beyond is refused naming the field; at the bound
        // its own check refuses exactly when the bracket is open (another parameter's
        // envelope may still object, naming the other field).
        for (bound, open, out) in [(d.min, open_lo, -1.0), (d.max, open_hi, 1.0)] {
            let Some(bound) = bound else { continue };
            let beyond = bound + out * 1e-9 * bound.abs().max(1.0);
            let field = rejected_field(d.path, beyond);
            assert_eq!(field, Some(d.path), "{} = {beyond}", d.path);
            let at = rejected_field(d.path, bound);
            assert_eq!(at == Some(d.path), open, "{} = {bound}: {at:?}", d.path);
            probed += 1;
        }
    }
    assert!(probed > 50, "{probed} bounds probed");
}

#[test]
fn the_example_configuration_comments_each_key_with_its_entry() {
    let text = include_str!("../../config/controller.toml");
    let mut section = String::new();
    let mut seen = Vec::new();
    for line in text.lines() {
        if let Some(s) = line.strip_prefix('[') {
            section = s.trim_end_matches(']').to_string();
            continue;
        }
        let Some((key, rest)) = line.split_once('=') else {
            continue;
        };
        let key = key.trim();
        if line.starts_with('#') || key.contains(' ') || key.is_empty() {
            continue;
        }
        let path = format!("{section}.{key}");
        let Some(doc) = param_doc(&path) else {
            assert_eq!(path, "tank.switching", "{line}");
            continue;
        };
        let comment = rest.split_once('#').map(|(_, c)| c.trim());
        assert_eq!(comment, Some(toml_comment(doc).as_str()), "{path}");
        seen.push(path);
    }
    assert_eq!(seen.len(), PARAM_DOCS.len(), "{seen:?}");
}

#[test]
fn the_dashboards_table_is_current() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../dashboard/src/gains_meta.ts");
    let generated = control::param_docs_typescript();
    if std::env::var_os("PHRI_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let committed =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        committed == generated,
        "{} is stale: run `PHRI_BLESS=1 cargo test -p phri-control --test params_doc` and commit it",
        path.display()
    );
}

#[test]
fn the_switching_kinds_and_bands_are_the_tanks() {
    use control::{SWITCHING_BANDS, SWITCHING_KINDS, TankSwitching};
    for kind in SWITCHING_KINDS {
        let parsed: Result<TankSwitching, _> =
            serde_json::from_value(serde_json::json!({ "kind": kind }));
        assert!(parsed.is_ok(), "{kind}: {parsed:?}");
    }
    assert!(serde_json::from_value::<TankSwitching>(serde_json::json!({"kind": "soft"})).is_err());
    let smooth = serde_json::to_value(
        serde_json::from_value::<TankSwitching>(serde_json::json!({"kind": "smooth"})).unwrap(),
    )
    .unwrap();
    let mut fields: Vec<&str> = smooth
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .filter(|k| *k != "kind")
        .collect();
    let mut documented: Vec<&str> = SWITCHING_BANDS.iter().map(|b| b.key).collect();
    fields.sort();
    documented.sort();
    assert_eq!(fields, documented);
    // Each band's range against validate: open at 0, and `(0, max)` or `(0, 1e3]` above.
    let max = ControllerParams::default().tank.max;
    for b in SWITCHING_BANDS {
        let with = |v: f64| {
            let mut json = serde_json::to_value(ControllerParams::default()).unwrap();
            json["tank"]["switching"] = smooth.clone();
            json["tank"]["switching"][b.key] = Value::from(v);
            let params: ControllerParams = serde_json::from_value(json).unwrap();
            params.validate().err().map(|e| e.field)
        };
        let field = format!("tank.switching.{}", b.key);
        assert_eq!(with(0.0), Some(field.as_str()), "{}", b.key);
        let hi = if b.range == "(0, max)" {
            assert_eq!(with(max), Some(field.as_str()), "{}", b.key);
            max * 0.999
        } else {
            assert_eq!(b.range, "(0, 1e3]");
            assert_eq!(with(1e3 * (1.0 + 1e-9)), Some(field.as_str()));
            1e3
        };
        assert_eq!(with(hi), None, "{} = {hi}", b.key);
    }
}
