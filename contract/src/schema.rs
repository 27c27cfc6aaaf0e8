//! The contract as JSON Schema (draft 2020-12) and as TypeScript, both generated from the
//! types here. `contract/tests/generated.rs` compares them with the committed
//! `contract/schema/phri.schema.json` and `dashboard/src/contract.ts`;
//! `PHRI_BLESS=1 cargo test -p phri-contract --test generated` rewrites both.

use schemars::generate::SchemaSettings;
use schemars::{JsonSchema, SchemaGenerator};
use serde_json::{Map, Value, json};

use crate::{
    Ack, AcknowledgeRequest, CycleRequest, ErrorReply, Event, Fault, HealthReport, Recording,
    RecordingIndex, Sample, StreamMessage, TeachRequest, TeleopSample, VirtualForceRequest,
};

fn generator() -> SchemaGenerator {
    SchemaGenerator::new(SchemaSettings::draft2020_12())
}

/// Every type of the contract under `$defs`, by name.
pub fn definitions() -> Map<String, Value> {
    let mut g = generator();
    g.subschema_for::<Sample>();
    g.subschema_for::<Event>();
    g.subschema_for::<Fault>();
    g.subschema_for::<HealthReport>();
    g.subschema_for::<Recording>();
    g.subschema_for::<RecordingIndex>();
    g.subschema_for::<CycleRequest>();
    g.subschema_for::<TeachRequest>();
    g.subschema_for::<VirtualForceRequest>();
    g.subschema_for::<TeleopSample>();
    g.subschema_for::<AcknowledgeRequest>();
    g.subschema_for::<Ack>();
    g.subschema_for::<ErrorReply>();
    g.subschema_for::<StreamMessage>();
    let mut defs = g.take_definitions(true);
    defs.sort_keys();
    defs
}

/// The whole contract as one JSON Schema document: the types under `$defs`.
pub fn json_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.invalid/phri/contract.schema.json",
        "title": "phri contract",
        "description": "What the bridge, the server and the dashboard exchange (docs/topics.md). Generated from the phri-contract crate: do not edit.",
        "$defs": Value::Object(definitions()),
    })
}

/// One type's schema with everything inlined (no `$ref`), for the MCAP channel of
/// `/phri/state`, which readers such as Foxglove take as one document.
pub fn inline_schema<T: JsonSchema>(title: &str) -> Value {
    let mut settings = SchemaSettings::draft2020_12();
    settings.inline_subschemas = true;
    let mut v = settings
        .into_generator()
        .into_root_schema_for::<T>()
        .to_value();
    if let Some(o) = v.as_object_mut() {
        o.insert("title".into(), Value::String(title.into()));
    }
    v
}

/// The contract as TypeScript declarations, one per type of [`definitions`].
pub fn typescript() -> String {
    typescript_of(
        &definitions(),
        "// Generated from the phri-contract crate (contract/src/schema.rs): do not edit.\n\
         // `PHRI_BLESS=1 cargo test -p phri-contract --test generated` regenerates it.\n",
    )
}

/// TypeScript declarations of JSON Schema definitions (`$defs`, or an OpenAPI document's
/// `components/schemas`: a `$ref` names its type by its last segment), after `header`.
/// Objects become interfaces, `oneOf`s unions with each alternative's description,
/// fixed-length arrays tuples.
pub fn typescript_of(defs: &Map<String, Value>, header: &str) -> String {
    let mut out = String::from(header);
    let mut names: Vec<&String> = defs.keys().collect();
    names.sort();
    for name in names {
        let schema = &defs[name];
        out.push('\n');
        doc(&mut out, schema, "");
        if let Some(alts) = schema.get("oneOf").and_then(Value::as_array) {
            out.push_str(&format!("export type {name} =\n"));
            for a in alts {
                doc(&mut out, a, "  ");
                out.push_str(&format!("  | {}\n", ts_type(a, "  ")));
            }
            out.insert(out.len() - 1, ';');
            continue;
        }
        let body = ts_type(schema, "");
        if schema.get("type").and_then(Value::as_str) == Some("object")
            && schema.get("properties").is_some()
        {
            out.push_str(&format!("export interface {name} {body}\n"));
        } else {
            out.push_str(&format!("export type {name} = {body};\n"));
        }
    }
    out
}

fn doc(out: &mut String, schema: &Value, indent: &str) {
    if let Some(d) = schema.get("description").and_then(Value::as_str) {
        let lines: Vec<&str> = d.lines().collect();
        if lines.len() == 1 {
            out.push_str(&format!("{indent}/** {} */\n", lines[0]));
        } else {
            out.push_str(&format!("{indent}/**\n"));
            for l in lines {
                out.push_str(&format!("{indent} * {l}\n").replace(" * \n", " *\n"));
            }
            out.push_str(&format!("{indent} */\n"));
        }
    }
}

fn ts_type(schema: &Value, indent: &str) -> String {
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        return r.rsplit('/').next().unwrap_or("unknown").to_string();
    }
    if let Some(c) = schema.get("const") {
        return c.to_string();
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array) {
        return e
            .iter()
            .map(Value::to_string)
            .collect::<Vec<_>>()
            .join(" | ");
    }
    if let Some(parts) = schema.get("allOf").and_then(Value::as_array) {
        return parts
            .iter()
            .map(|a| {
                let t = ts_type(a, indent);
                if t.contains(" | ") && !t.starts_with('{') {
                    format!("({t})")
                } else {
                    t
                }
            })
            .collect::<Vec<_>>()
            .join(" & ");
    }
    for key in ["oneOf", "anyOf"] {
        if let Some(alts) = schema.get(key).and_then(Value::as_array) {
            return alts
                .iter()
                .map(|a| ts_type(a, indent))
                .collect::<Vec<_>>()
                .join(" | ");
        }
    }
    let types: Vec<&str> = match schema.get("type") {
        Some(Value::String(t)) => vec![t.as_str()],
        Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
        _ => return "unknown".into(),
    };
    types
        .iter()
        .map(|t| match *t {
            "number" | "integer" => "number".to_string(),
            "string" => "string".to_string(),
            "boolean" => "boolean".to_string(),
            "null" => "null".to_string(),
            "array" => array(schema, indent),
            "object" => object(schema, indent),
            _ => "unknown".to_string(),
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

fn array(schema: &Value, indent: &str) -> String {
    let item = schema
        .get("items")
        .map_or_else(|| "unknown".to_string(), |i| ts_type(i, indent));
    let (min, max) = (
        schema.get("minItems").and_then(Value::as_u64),
        schema.get("maxItems").and_then(Value::as_u64),
    );
    match (min, max) {
        (Some(a), Some(b)) if a == b && a <= 16 => {
            format!("[{}]", vec![item; a as usize].join(", "))
        }
        _ if item.contains(' ') => format!("({item})[]"),
        _ => format!("{item}[]"),
    }
}

fn object(schema: &Value, indent: &str) -> String {
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        return "Record<string, unknown>".into();
    };
    let required: Vec<&str> = schema
        .get("required")
        .and_then(Value::as_array)
        .map(|r| r.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let inner = format!("{indent}  ");
    let mut out = String::from("{\n");
    for (name, p) in props {
        doc(&mut out, p, &inner);
        let optional = if required.contains(&name.as_str()) {
            ""
        } else {
            "?"
        };
        out.push_str(&format!(
            "{inner}{name}{optional}: {};\n",
            ts_type(p, &inner)
        ));
    }
    out.push_str(&format!("{indent}}}"));
    out
}
