//! The committed JSON Schema and TypeScript types are what the contract generates today.
//! `PHRI_BLESS=1 cargo test -p phri-contract --test generated` rewrites them.

use std::path::PathBuf;

fn check(path: PathBuf, generated: String) {
    if std::env::var_os("PHRI_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let committed =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        committed == generated,
        "{} is stale: run `PHRI_BLESS=1 cargo test -p phri-contract --test generated` and commit it",
        path.display()
    );
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_json_schema_is_current() {
    let text = serde_json::to_string_pretty(&contract::schema::json_schema()).unwrap() + "\n";
    check(root().join("schema/phri.schema.json"), text);
}

#[test]
fn the_dashboards_types_are_current() {
    check(
        root().join("../dashboard/src/contract.ts"),
        contract::schema::typescript(),
    );
}
