//! The dashboard's files, embedded at build time (server/build.rs): a copied or installed
//! binary serves them from any directory.

include!(concat!(env!("OUT_DIR"), "/dashboard.rs"));

/// The embedded file at `path` (below `dist/`, `/`-separated), if there is one.
pub fn file(path: &str) -> Option<&'static [u8]> {
    FILES
        .binary_search_by(|(p, _)| (*p).cmp(path))
        .ok()
        .map(|i| FILES[i].1)
}

/// The content type served for `path`, from its extension.
pub fn content_type(path: &str) -> &'static str {
    match path.rsplit_once('.').map(|(_, e)| e) {
        Some("html") => "text/html; charset=utf-8",
        Some("js") => "text/javascript",
        Some("css") => "text/css",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("ico") => "image/x-icon",
        _ => "application/octet-stream",
    }
}

/// The page served at `/` when no dashboard was embedded: what is missing and what to do.
pub fn missing_page(why: &str) -> String {
    let why = why
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;");
    format!(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>phri: no dashboard</title></head>\
         <body style=\"font-family: sans-serif; max-width: 40em; margin: 3em auto\">\
         <h1>This phri was built without its dashboard</h1><p>{why}.</p>\
         <p>The dashboard is built by <code>cargo build</code> when Node.js 20 or later and npm are \
         installed. Install them and build again, or point <code>http.dashboard_dir</code> at a built \
         <code>dashboard/dist</code>. The REST API (<a href=\"/api/docs\">/api/docs</a>) and the Zenoh \
         topics work without it.</p></body></html>"
    )
}
