//! The REST reference in Markdown, rendered from the OpenAPI document.
//!
//! docs/rest.md is this function's output (`phri server openapi --format markdown`); a test
//! compares the two, so the reference cannot drift from the handlers' annotations.

use std::fmt::Write;

use serde_json::Value;

/// The Markdown reference of an OpenAPI 3 document (as JSON).
pub fn markdown(doc: &Value) -> String {
    let mut out = String::new();
    let title = doc["info"]["title"].as_str().unwrap_or("API");
    let _ = writeln!(out, "# REST reference: {title}\n");
    let _ = writeln!(
        out,
        "<!-- Generated from the server's OpenAPI document by `phri server openapi --format \
         markdown`; do not edit by hand. server/tests/reference.rs fails when it is stale. -->\n"
    );
    if let Some(d) = doc["info"]["description"].as_str() {
        let _ = writeln!(out, "{d}\n");
    }
    let _ = writeln!(
        out,
        "The machine-readable document is served at `GET /api/openapi.json` and an interactive \
         page at `/api/docs`. Errors are `application/problem+json` (schema `Problem`): `title` \
         names what is wrong, `detail` where.\n"
    );

    let ops = operations(doc);
    let _ = writeln!(out, "## Endpoints\n");
    let _ = writeln!(out, "| method | path | what | token |");
    let _ = writeln!(out, "|---|---|---|---|");
    for op in &ops {
        let _ = writeln!(
            out,
            "| {} | [`{}`](#{}) | {} | {} |",
            op.method.to_uppercase(),
            op.path,
            anchor(op.method, op.path),
            cell(op.value["summary"].as_str().unwrap_or("")),
            if needs_token(op.value) { "yes" } else { "no" }
        );
    }
    out.push('\n');

    let mut tag = String::new();
    for op in &ops {
        let t = op.value["tags"][0].as_str().unwrap_or("other");
        if t != tag {
            tag = t.to_string();
            let _ = writeln!(out, "## {tag}\n");
        }
        operation(&mut out, op);
    }

    let _ = writeln!(out, "## Schemas\n");
    if let Some(schemas) = doc["components"]["schemas"].as_object() {
        for (name, s) in schemas {
            schema_section(&mut out, name, s);
        }
    }
    out
}

struct Op<'a> {
    path: &'a str,
    method: &'a str,
    value: &'a Value,
}

/// Operations by tag (in the document's tag order), then by path and method.
fn operations(doc: &Value) -> Vec<Op<'_>> {
    let tags: Vec<&str> = doc["tags"]
        .as_array()
        .map(|a| a.iter().filter_map(|t| t["name"].as_str()).collect())
        .unwrap_or_default();
    let rank = |op: &Op| {
        let t = op.value["tags"][0].as_str().unwrap_or("");
        tags.iter().position(|x| *x == t).unwrap_or(tags.len())
    };
    let mut ops = Vec::new();
    if let Some(paths) = doc["paths"].as_object() {
        for (path, item) in paths {
            for method in ["get", "put", "post", "delete", "patch"] {
                if item.get(method).is_some() {
                    ops.push(Op {
                        path,
                        method,
                        value: &item[method],
                    });
                }
            }
        }
    }
    ops.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.path.cmp(b.path)));
    ops
}

fn needs_token(op: &Value) -> bool {
    op["security"]
        .as_array()
        .is_some_and(|s| s.iter().any(|r| r.get("bearer").is_some()))
}

/// A GitHub-style heading anchor for `### METHOD /path`.
fn anchor(method: &str, path: &str) -> String {
    format!("{method} {path}")
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            'a'..='z' | '0'..='9' | '-' | '_' => Some(c),
            ' ' => Some('-'),
            _ => None,
        })
        .collect()
}

/// Text made safe for one table cell.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn operation(out: &mut String, op: &Op) {
    let v = op.value;
    let _ = writeln!(out, "### {} {}\n", op.method.to_uppercase(), op.path);
    if let Some(s) = v["summary"].as_str() {
        let _ = writeln!(out, "{s}\n");
    }
    if let Some(d) = v["description"].as_str() {
        let _ = writeln!(out, "{d}\n");
    }
    if needs_token(v) {
        let _ = writeln!(
            out,
            "Needs the API token (`Authorization: Bearer <token>`).\n"
        );
    }
    if let Some(params) = v["parameters"].as_array().filter(|p| !p.is_empty()) {
        let _ = writeln!(out, "| parameter | in | type | required | description |");
        let _ = writeln!(out, "|---|---|---|---|---|");
        for p in params {
            let _ = writeln!(
                out,
                "| `{}` | {} | {} | {} | {} |",
                p["name"].as_str().unwrap_or(""),
                p["in"].as_str().unwrap_or(""),
                type_of(&p["schema"]),
                if p["required"].as_bool().unwrap_or(false) {
                    "yes"
                } else {
                    "no"
                },
                cell(p["description"].as_str().unwrap_or(""))
            );
        }
        out.push('\n');
    }
    if let Some(body) = v["requestBody"].as_object() {
        let required = body
            .get("required")
            .and_then(Value::as_bool)
            .unwrap_or(false);
        if let Some(content) = body.get("content").and_then(Value::as_object) {
            for (media, c) in content {
                let _ = writeln!(
                    out,
                    "Body{}: `{media}`, {}\n",
                    if required { "" } else { " (optional)" },
                    type_of(&c["schema"])
                );
            }
        }
    }
    if let Some(responses) = v["responses"].as_object() {
        let _ = writeln!(out, "| status | meaning | body |");
        let _ = writeln!(out, "|---|---|---|");
        for (status, r) in responses {
            let body = r["content"]
                .as_object()
                .map(|c| {
                    c.iter()
                        .map(|(media, m)| {
                            if m["schema"].is_null() {
                                format!("`{media}`")
                            } else {
                                format!("`{media}` {}", type_of(&m["schema"]))
                            }
                        })
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default();
            let meaning = r["description"]
                .as_str()
                .filter(|d| !d.is_empty())
                .unwrap_or_else(|| reason(status));
            let _ = writeln!(out, "| {status} | {} | {body} |", cell(meaning));
        }
        out.push('\n');
    }
}

/// The usual meaning of a status this API answers.
fn reason(status: &str) -> &'static str {
    match status {
        "200" => "OK",
        "201" => "Created",
        "202" => "Accepted",
        "204" => "No Content",
        "101" => "Switching Protocols",
        "400" => "Bad Request",
        "401" => "Unauthorized",
        "404" => "Not Found",
        "409" => "Conflict",
        "503" => "Service Unavailable",
        "504" => {
            "Gateway Timeout: the robot did not answer in time, or could not be reached (the detail says which)"
        }
        "4XX" => "The request is refused; the problem says why",
        "5XX" => "The server or the robot failed; the problem says why",
        _ => "",
    }
}

fn schema_section(out: &mut String, name: &str, s: &Value) {
    let _ = writeln!(out, "### {name}\n");
    if let Some(d) = s["description"].as_str() {
        let _ = writeln!(out, "{d}\n");
    }
    // `allOf`: the named parts by link, the inline parts' fields in the table.
    let parts: Vec<&Value> = match s["allOf"].as_array() {
        Some(all) => {
            let named: Vec<String> = all
                .iter()
                .filter(|p| p.get("$ref").is_some())
                .map(type_of)
                .collect();
            if !named.is_empty() {
                let _ = writeln!(out, "Every field of {}, and:\n", named.join(", "));
            }
            all.iter().filter(|p| p.get("$ref").is_none()).collect()
        }
        None => vec![s],
    };
    let mut required: Vec<&str> = Vec::new();
    let mut props: Vec<(&String, &Value)> = Vec::new();
    for part in &parts {
        if let Some(r) = part["required"].as_array() {
            required.extend(r.iter().filter_map(Value::as_str));
        }
        if let Some(p) = part["properties"].as_object() {
            props.extend(p.iter());
        }
    }
    match props.is_empty() {
        false => {
            let _ = writeln!(out, "| field | type | required | description |");
            let _ = writeln!(out, "|---|---|---|---|");
            for (field, p) in props {
                let _ = writeln!(
                    out,
                    "| `{field}` | {} | {} | {} |",
                    type_of(p),
                    if required.contains(&field.as_str()) {
                        "yes"
                    } else {
                        "no"
                    },
                    cell(p["description"].as_str().unwrap_or(""))
                );
            }
            out.push('\n');
        }
        true => {
            let _ = writeln!(out, "Type: {}\n", type_of(s));
        }
    }
}

/// A schema's type in a few words: `string`, `array of number`, a link to a named schema.
fn type_of(s: &Value) -> String {
    if let Some(r) = s["$ref"].as_str() {
        let name = r.rsplit('/').next().unwrap_or(r);
        return format!("[{name}](#{})", name.to_lowercase());
    }
    for key in ["oneOf", "anyOf"] {
        if let Some(alts) = s[key].as_array() {
            let parts: Vec<String> = alts.iter().map(type_of).collect();
            return parts.join(" or ");
        }
    }
    if let Some(all) = s["allOf"].as_array() {
        let parts: Vec<String> = all.iter().map(type_of).collect();
        return parts.join(" and ");
    }
    if let Some(values) = s["enum"].as_array() {
        let parts: Vec<String> = values.iter().map(|v| format!("`{v}`")).collect();
        return format!("one of {}", parts.join(", "));
    }
    let base = match &s["type"] {
        Value::String(t) => t.clone(),
        Value::Array(ts) => ts
            .iter()
            .filter_map(Value::as_str)
            .collect::<Vec<_>>()
            .join(" or "),
        _ if s.get("properties").is_some() => "object".to_string(),
        _ => "any".to_string(),
    };
    let mut text = if base.contains("array") {
        base.replace("array", &format!("array of {}", type_of(&s["items"])))
    } else {
        base
    };
    if let Some(f) = s["format"].as_str() {
        text = format!("{text} ({f})");
    }
    if s["minimum"].is_number() || s["maximum"].is_number() {
        let lo = s["minimum"]
            .as_f64()
            .map(|v| v.to_string())
            .unwrap_or_default();
        let hi = s["maximum"]
            .as_f64()
            .map(|v| v.to_string())
            .unwrap_or_default();
        text = format!("{text}, {lo}..{hi}");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn types_read_as_words() {
        let t = |v: Value| type_of(&v);
        assert_eq!(t(serde_json::json!({"type": "string"})), "string");
        assert_eq!(
            t(
                serde_json::json!({"type": ["array", "null"], "items": {"type": "number", "format": "double"}})
            ),
            "array of number (double) or null"
        );
        assert_eq!(
            t(serde_json::json!({"$ref": "#/components/schemas/Problem"})),
            "[Problem](#problem)"
        );
        assert_eq!(
            t(serde_json::json!({"enum": ["a", "b"]})),
            "one of `\"a\"`, `\"b\"`"
        );
    }

    #[test]
    fn anchors_match_github_headings() {
        assert_eq!(anchor("get", "/api/runs/{id}/mcap"), "get-apirunsidmcap");
    }
}
