//! docs/rest.md is the REST reference rendered from the OpenAPI document; it must be current.

use server::cli::{OpenapiFormat, openapi_text};

#[test]
fn docs_rest_md_is_the_rendered_openapi_document() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/rest.md");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let rendered = openapi_text(OpenapiFormat::Markdown);
    assert!(
        committed == rendered,
        "docs/rest.md is stale: regenerate it with\n  \
         cargo run -- server openapi --format markdown > docs/rest.md"
    );
}

#[test]
fn the_dashboards_rest_types_are_the_documents_schemas() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../dashboard/src/rest.ts");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let rendered = openapi_text(OpenapiFormat::Typescript);
    assert!(
        committed == rendered,
        "dashboard/src/rest.ts is stale: regenerate it with\n  \
         cargo run -- server openapi --format typescript > dashboard/src/rest.ts"
    );
    for name in [
        "ModelInfo",
        "RunInfo",
        "DemonstrationInfo",
        "RobotDetail",
        "Problem",
    ] {
        assert!(
            rendered.contains(&format!("export interface {name} "))
                || rendered.contains(&format!("export type {name} ")),
            "{name} missing"
        );
    }
}

#[test]
fn the_reference_names_every_path_of_the_document() {
    let json: serde_json::Value =
        serde_json::from_str(&openapi_text(OpenapiFormat::Json)).expect("the document is JSON");
    let markdown = openapi_text(OpenapiFormat::Markdown);
    let paths = json["paths"].as_object().expect("paths");
    assert!(paths.len() >= 20, "{} paths", paths.len());
    for (path, item) in paths {
        for method in item.as_object().expect("path item").keys() {
            let heading = format!("### {} {path}\n", method.to_uppercase());
            assert!(
                markdown.contains(&heading),
                "no section for {method} {path}"
            );
        }
    }
    for name in json["components"]["schemas"]
        .as_object()
        .expect("schemas")
        .keys()
    {
        assert!(
            markdown.contains(&format!("### {name}\n")),
            "no section for schema {name}"
        );
    }
}
