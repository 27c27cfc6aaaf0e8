//! Embeds the dashboard (`dashboard/dist`) in the server, building it first when it is stale.
//!
//! The dashboard is stale when `dist/index.html` is missing or older than any of its sources
//! (`src/`, `public/`, the URDF it bundles, `index.html`, `package.json`, `package-lock.json`, `tsconfig.json`,
//! `vite.config.ts`). Then, if `npm` is on the PATH, this runs `npm ci` (when `node_modules`
//! is missing or older than the lock file) and `npm run build`. Without Node, or if the build
//! fails, the server still builds: it embeds no files and serves a page that says what is
//! missing, and every later build tries again. `PHRI_DASHBOARD_BUILD=0` skips the npm step (the files in `dist/` are embedded as
//! they are).
//!
//! The output is `$OUT_DIR/dashboard.rs`: the list of `(path, bytes)` and, when there are
//! none, the reason.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

const SOURCES: [&str; 8] = [
    "src",
    "public",
    // The 3-D view bundles the arm's URDF.
    "../sim/urdf/lwr4plus.urdf",
    "index.html",
    "package.json",
    "package-lock.json",
    "tsconfig.json",
    "vite.config.ts",
];

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let dashboard = manifest.join("../dashboard");
    let dist = dashboard.join("dist");
    for s in SOURCES {
        println!("cargo::rerun-if-changed={}", dashboard.join(s).display());
    }
    println!("cargo::rerun-if-env-changed=PHRI_DASHBOARD_BUILD");

    let mut missing = None;
    let mut built_here = false;
    let sources_exist = dashboard.join("package.json").exists();
    if sources_exist && stale(&dashboard) {
        if std::env::var("PHRI_DASHBOARD_BUILD").as_deref() == Ok("0") {
            println!(
                "cargo::warning=dashboard/dist is older than its sources or missing (PHRI_DASHBOARD_BUILD=0: not rebuilt)"
            );
        } else if let Err(why) = build(&dashboard) {
            println!("cargo::warning=the dashboard is not embedded: {why}");
            missing = Some(why);
        } else {
            built_here = true;
        }
    }
    // A `dist/` built by hand (`npm run build`, scripts/setup) is embedded again. One this
    // script just wrote is not watched: its files are newer than this run's start, and cargo
    // would run the script again at every build.
    if !built_here {
        println!("cargo::rerun-if-changed={}", dist.display());
    }
    let mut files = Vec::new();
    if dist.join("index.html").exists() {
        collect(&dist, &dist, &mut files);
        files.sort();
    } else if missing.is_none() {
        missing = Some(if sources_exist {
            "dashboard/dist/index.html does not exist: run `npm ci && npm run build` in dashboard/, then build again".to_string()
        } else {
            "the dashboard's sources (dashboard/) were not next to the server's when it was built"
                .to_string()
        });
    }
    // A build that failed half-way leaves no page to serve. And the next build tries again
    // (Node may be installed by then): a watched path that never exists makes cargo rerun
    // this script every time until the dashboard is embedded.
    if missing.is_some() {
        files.clear();
        let never = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"))
            .join("until-the-dashboard-is-built");
        println!("cargo::rerun-if-changed={}", never.display());
    }

    let mut out = String::from(
        "/// The dashboard's files: path below `dist/` and contents.\n\
         pub static FILES: &[(&str, &[u8])] = &[\n",
    );
    // Copies in OUT_DIR are what gets included: the crate then depends on files only this
    // script writes, never on a `dist/` that npm or a person may replace or delete.
    let copies =
        PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("dashboard");
    let _ = std::fs::remove_dir_all(&copies);
    for (rel, abs) in &files {
        let copy = copies.join(rel);
        std::fs::create_dir_all(copy.parent().expect("below OUT_DIR"))
            .expect("OUT_DIR is writable");
        std::fs::copy(abs, &copy).expect("dist/ is readable");
        let copy = copy.to_string_lossy();
        out.push_str(&format!("    ({rel:?}, include_bytes!({copy:?})),\n"));
    }
    out.push_str("];\n");
    out.push_str(&format!(
        "/// Why no dashboard was embedded, if none was.\npub static MISSING: Option<&str> = {missing:?};\n"
    ));
    let target =
        PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("dashboard.rs");
    std::fs::write(target, out).expect("OUT_DIR is writable");
}

fn modified(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// The newest modification time below `path` (a file or a directory).
fn newest(path: &Path) -> Option<SystemTime> {
    let meta = std::fs::metadata(path).ok()?;
    if !meta.is_dir() {
        return meta.modified().ok();
    }
    std::fs::read_dir(path)
        .ok()?
        .filter_map(Result::ok)
        .filter_map(|e| newest(&e.path()))
        .max()
}

fn stale(dashboard: &Path) -> bool {
    let Some(built) = modified(&dashboard.join("dist/index.html")) else {
        return true;
    };
    SOURCES
        .iter()
        .filter_map(|s| newest(&dashboard.join(s)))
        .any(|t| t > built)
}

fn build(dashboard: &Path) -> Result<(), String> {
    let npm = if cfg!(windows) { "npm.cmd" } else { "npm" };
    let installed = modified(&dashboard.join("node_modules/.package-lock.json"));
    let lock = modified(&dashboard.join("package-lock.json"));
    let run = |args: &[&str]| -> Result<(), String> {
        let status = Command::new(npm)
            .args(args)
            .current_dir(dashboard)
            .status()
            .map_err(|e| {
                format!("`npm` could not be run ({e}): install Node.js 20 or later and npm, then build again")
            })?;
        if status.success() {
            Ok(())
        } else {
            Err(format!(
                "`npm {}` in dashboard/ failed ({status}); run it there to see why",
                args.join(" ")
            ))
        }
    };
    if installed.is_none() || lock > installed {
        run(&["ci", "--no-audit", "--no-fund", "--loglevel=error"])?;
    }
    run(&["run", "--silent", "build"])
}

/// Every file below `dir`, as (path relative to `root` with `/`, absolute path).
fn collect(root: &Path, dir: &Path, files: &mut Vec<(String, String)>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.filter_map(Result::ok) {
        let path = e.path();
        if path.is_dir() {
            collect(root, &path, files);
        } else if let Ok(rel) = path.strip_prefix(root) {
            let rel = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy())
                .collect::<Vec<_>>()
                .join("/");
            let abs = path.canonicalize().unwrap_or(path);
            files.push((rel, abs.to_string_lossy().into_owned()));
        }
    }
}
