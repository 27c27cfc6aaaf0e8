//! Every endpoint and error class in process: `app(state)` with `tower::ServiceExt::oneshot`,
//! a real SQLite file, a real Zenoh session (robots are played on it: liveliness tokens,
//! queryables, published events).

use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use axum::extract::connect_info::MockConnectInfo;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use server::config::ServerConfig;
use server::robots::Robots;
use server::{AppState, Inner, app};
use tower::ServiceExt;
use zenoh::Wait;

const TOKEN: &str = "test-token-0123456789";

struct T {
    state: AppState,
    _dir: tempfile::TempDir,
}

async fn setup() -> T {
    setup_with(|_| {}).await
}

async fn setup_with(tweak: impl FnOnce(&mut ServerConfig)) -> T {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::default();
    config.storage.data_dir = dir.path().to_path_buf();
    config.http.body_limit = 1 << 20;
    config.robots.timeout_ms = 1500;
    config.zenoh.mode = server::config::ZenohMode::Peer;
    config.zenoh.listen = vec![];
    tweak(&mut config);
    let session = zenoh::open(config.zenoh_config().unwrap()).await.unwrap();
    let (tx, rx) = tokio::sync::mpsc::channel(server::ingest::QUEUE);
    // Production's own query timeout (its minimum): a shorter one fails on a loaded host.
    let robots = Robots::start(
        session,
        Duration::from_millis(config.robots.timeout_ms),
        tx.clone(),
    )
    .await
    .unwrap();
    let runs_dir = dir.path().join("runs");
    std::fs::create_dir_all(&runs_dir).unwrap();
    let state = AppState::new(Inner {
        db: server::db::Db::open(&dir.path().join("phri.sqlite3")).unwrap(),
        robots,
        config,
        token: TOKEN.into(),
        runs_dir,
        auto_retrain: AtomicBool::new(false),
        ingest: tx,
        tickets: Default::default(),
        stream_clients: Default::default(),
        trainings: Default::default(),
        sessions: Default::default(),
        demonstrated: Default::default(),
    });
    tokio::spawn(server::ingest::run_ingest(state.clone(), rx));
    T { state, _dir: dir }
}

struct Answer {
    status: StatusCode,
    content_type: String,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&self.body)))
    }
    fn problem(&self) -> Value {
        assert_eq!(
            self.content_type,
            "application/problem+json",
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        let v = self.json();
        assert_eq!(v["status"], self.status.as_u16());
        v
    }
}

fn router(t: &T, from: [u8; 4]) -> Router {
    app(t.state.clone()).layer(MockConnectInfo(SocketAddr::from((from, 40000))))
}

async fn call_from(
    t: &T,
    from: [u8; 4],
    method: &str,
    uri: &str,
    ct: Option<&str>,
    body: impl Into<Body>,
    token: Option<&str>,
) -> Answer {
    let headers: Vec<(&str, &str)> = ct.map(|ct| ("content-type", ct)).into_iter().collect();
    send(t, from, method, uri, &headers, body.into(), token)
        .await
        .0
}

/// One request through the router, from `from`: the answer and its headers.
async fn send(
    t: &T,
    from: [u8; 4],
    method: &str,
    uri: &str,
    headers: &[(&str, &str)],
    body: Body,
    token: Option<&str>,
) -> (Answer, axum::http::HeaderMap) {
    let mut req = Request::builder().method(method).uri(uri);
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    if let Some(tok) = token {
        req = req.header(header::AUTHORIZATION, format!("Bearer {tok}"));
    }
    let res = router(t, from)
        .oneshot(req.body(body).unwrap())
        .await
        .unwrap();
    let status = res.status();
    let hdrs = res.headers().clone();
    let content_type = hdrs
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let body = res.into_body().collect().await.unwrap().to_bytes().to_vec();
    (
        Answer {
            status,
            content_type,
            body,
        },
        hdrs,
    )
}

async fn call(t: &T, method: &str, uri: &str, ct: Option<&str>, body: impl Into<Body>) -> Answer {
    call_from(t, [127, 0, 0, 1], method, uri, ct, body, Some(TOKEN)).await
}

async fn get(t: &T, uri: &str) -> Answer {
    call(t, "GET", uri, None, Body::empty()).await
}

/// A GET without a token from `from`.
async fn get_from(t: &T, from: [u8; 4], uri: &str) -> Answer {
    call_from(t, from, "GET", uri, None, Body::empty(), None).await
}

async fn post_json(t: &T, uri: &str, v: Value) -> Answer {
    call(t, "POST", uri, Some("application/json"), v.to_string()).await
}

fn demo_csv(seconds: f64) -> String {
    sim::scenario::reference_demonstration(seconds).to_csv()
}

async fn upload(t: &T, seconds: f64) -> i64 {
    let a = call(
        t,
        "POST",
        "/api/demonstrations?name=reference",
        Some("text/csv"),
        demo_csv(seconds),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    a.json()["id"].as_i64().unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn health_openapi_and_docs_are_open() {
    let t = setup().await;
    let a = get_from(&t, [10, 0, 0, 9], "/api/health").await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.json()["status"], "ok");
    let a = get_from(&t, [10, 0, 0, 9], "/api/openapi.json").await;
    assert_eq!(a.status, StatusCode::OK);
    let doc = a.json();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    for path in [
        "/api/demonstrations",
        "/api/models",
        "/api/runs/{id}/retrain",
        "/api/robots/{id}/stream",
        "/api/robots/{id}/gains",
    ] {
        assert!(doc["paths"][path].is_object(), "{path} documented");
    }
    assert!(doc["components"]["securitySchemes"]["bearer"].is_object());
    let a = get(&t, "/api/docs").await;
    assert_eq!(a.status, StatusCode::OK);
    let html = String::from_utf8(a.body).unwrap();
    assert!(
        html.contains("openapi.json") && !html.contains("https://"),
        "offline page"
    );
    let a = get(&t, "/api/nothing-here").await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    a.problem();
}

/// The `src` and `href` attributes of a page that name its own files (`./assets/...`).
fn own_files(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for (i, _) in html.match_indices(attr) {
            let rest = &html[i + attr.len()..];
            let value = &rest[..rest.find('"').unwrap()];
            if let Some(path) = value.strip_prefix("./").or(value.strip_prefix('/')) {
                out.push(path.to_string());
            }
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread")]
async fn the_dashboard_is_served_from_the_binary_whole() {
    let t = setup().await;
    let index = get_from(&t, [127, 0, 0, 1], "/").await;
    if let Some(why) = server::dashboard::MISSING {
        // Built without Node: the page says what is missing instead of a bare 404.
        assert_eq!(index.status, StatusCode::SERVICE_UNAVAILABLE);
        let page = String::from_utf8(index.body).unwrap();
        assert!(page.contains("built without its dashboard") && page.contains("Node.js"));
        assert!(page.contains(&why.replace('<', "&lt;").replace('>', "&gt;")));
        return;
    }
    // The page is the one `npm run build` wrote (scripts/setup builds it before the
    // tests), and every file it names is served with its type.
    assert_eq!(index.status, StatusCode::OK);
    assert_eq!(index.content_type, "text/html; charset=utf-8");
    let dist = concat!(env!("CARGO_MANIFEST_DIR"), "/../dashboard/dist/index.html");
    if let Ok(on_disk) = std::fs::read(dist) {
        assert_eq!(index.body, on_disk);
    }
    let html = String::from_utf8(index.body).unwrap();
    let files = own_files(&html);
    assert!(
        files.iter().any(|f| f.ends_with(".js")) && files.iter().any(|f| f.ends_with(".css")),
        "{files:?} in {html}"
    );
    for f in &files {
        let a = get_from(&t, [127, 0, 0, 1], &format!("/{f}")).await;
        assert_eq!(a.status, StatusCode::OK, "{f}");
        assert!(!a.body.is_empty(), "{f}");
        // The registered media types (RFC 9239, RFC 2318, SVG 1.1 appendix P).
        let expected = match f.rsplit_once('.').map(|(_, ext)| ext) {
            Some("js") => "text/javascript",
            Some("css") => "text/css",
            Some("svg") => "image/svg+xml",
            _ => panic!("{f}: a file of a kind this test does not know; add its type"),
        };
        assert_eq!(a.content_type, expected, "{f}");
    }
    for bad in ["/nope.js", "/assets/../../Cargo.toml", "/%2e%2e/Cargo.toml"] {
        let a = get_from(&t, [127, 0, 0, 1], bad).await;
        assert_eq!(a.status, StatusCode::NOT_FOUND, "{bad}");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn http_dashboard_dir_serves_a_directory_instead() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("index.html"), "<p>from disk</p>").unwrap();
    let path = dir.path().to_path_buf();
    let t = setup_with(|c| c.http.dashboard_dir = Some(path)).await;
    let a = get_from(&t, [127, 0, 0, 1], "/").await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.body, b"<p>from disk</p>");
    let empty = tempfile::tempdir().unwrap();
    let path = empty.path().to_path_buf();
    let t = setup_with(|c| c.http.dashboard_dir = Some(path)).await;
    let a = get_from(&t, [127, 0, 0, 1], "/").await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    let detail = a.problem()["detail"].as_str().unwrap().to_string();
    assert!(
        detail.contains("http.dashboard_dir") && detail.contains("no index.html"),
        "{detail}"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn mutations_need_the_token_and_reads_need_it_off_loopback() {
    let t = setup().await;
    let csv = demo_csv(1.0);
    let a = call_from(
        &t,
        [127, 0, 0, 1],
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        csv.clone(),
        None,
    )
    .await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED);
    assert_eq!(a.problem()["field"], "Authorization");
    let a = call_from(
        &t,
        [127, 0, 0, 1],
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        csv.clone(),
        Some("wrong-token-0123456789"),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED);
    let a = get_from(&t, [127, 0, 0, 1], "/api/demonstrations").await;
    assert_eq!(a.status, StatusCode::OK, "open read on loopback");
    let a = get_from(&t, [10, 1, 2, 3], "/api/demonstrations").await;
    assert_eq!(
        a.status,
        StatusCode::UNAUTHORIZED,
        "reads from elsewhere need the token"
    );
    let a = call_from(
        &t,
        [10, 1, 2, 3],
        "GET",
        "/api/demonstrations",
        None,
        Body::empty(),
        Some(TOKEN),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    let a = get_from(
        &t,
        [10, 1, 2, 3],
        &format!("/api/demonstrations?access_token={TOKEN}"),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::BAD_REQUEST,
        "the token never goes into a URL"
    );
    assert_eq!(a.problem()["field"], "access_token");
    assert_eq!(
        get(&t, "/api/demonstrations").await.json(),
        json!([]),
        "nothing stored"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn demonstrations_round_trip_in_csv_and_json() {
    let t = setup().await;
    let id = upload(&t, 2.0).await;
    let a = post_json(&t, "/api/demonstrations", json!({"name": "line", "t": (0..50).map(|i| i as f64 * 0.02).collect::<Vec<_>>(), "p": (0..50).map(|i| [0.5, i as f64 * 0.002, 0.4]).collect::<Vec<_>>()})).await;
    assert_eq!(a.status, StatusCode::CREATED);
    let second = a.json();
    assert_eq!(second["name"], "line");
    assert_eq!(second["samples"], 50);
    let list = get(&t, "/api/demonstrations").await.json();
    assert_eq!(list.as_array().unwrap().len(), 2);
    assert_eq!(list[0]["id"], id, "newest last");
    let one = get(&t, &format!("/api/demonstrations/{id}")).await.json();
    assert_eq!(one["name"], "reference");
    assert_eq!(one["source"], "upload");
    assert_eq!(one["t"].as_array().unwrap().len(), 2001);
    assert!((one["duration"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    let a = call(
        &t,
        "DELETE",
        &format!("/api/demonstrations/{}", second["id"]),
        None,
        Body::empty(),
    )
    .await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    let a = get(&t, &format!("/api/demonstrations/{}", second["id"])).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    a.problem();
}

/// A 2 s reference movement whose tool turns by 30 degrees about z on the same profile.
fn turning_demonstration() -> control::Demonstration {
    let d = sim::scenario::reference_demonstration(2.0);
    let q = d
        .times()
        .iter()
        .map(|t| {
            let r = nalgebra::UnitQuaternion::from_scaled_axis(
                control::Vec3::z() * (30f64.to_radians() * t / 2.0),
            );
            [r.w, r.i, r.j, r.k]
        })
        .collect();
    let p = d.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    control::Demonstration::with_orientation(d.times().to_vec(), p, q).unwrap()
}

/// Issue 17: demonstrations keep their orientation (CSV `qw,qx,qy,qz` or JSON `q`), a model
/// trained from one learns it, and a run whose samples carry the orientation retrains into
/// a model with orientation.
#[tokio::test(flavor = "multi_thread")]
async fn orientations_are_stored_learned_and_retrained_from() {
    let t = setup().await;
    let demo = turning_demonstration();
    let a = call(
        &t,
        "POST",
        "/api/demonstrations?name=turning",
        Some("text/csv"),
        demo.to_csv(),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let id = a.json()["id"].as_i64().unwrap();
    let one = get(&t, &format!("/api/demonstrations/{id}")).await.json();
    let q = one["q"].as_array().expect("the orientation is kept");
    assert_eq!(q.len(), demo.len());
    let last = demo.orientations().unwrap().last().unwrap();
    let stored: Vec<f64> = q
        .last()
        .unwrap()
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (stored[0] - last.w).abs() < 1e-12 && (stored[3] - last.k).abs() < 1e-12,
        "{stored:?} vs {last}"
    );
    // JSON with `q`, and a position-only upload has none.
    let a = post_json(
        &t,
        "/api/demonstrations",
        json!({"t": demo.times(), "p": demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
               "q": demo.orientations().unwrap().iter().map(|q| [q.w, q.i, q.j, q.k]).collect::<Vec<_>>()}),
    )
    .await;
    assert_eq!(a.status, StatusCode::CREATED);
    let plain = upload(&t, 2.0).await;
    assert!(
        get(&t, &format!("/api/demonstrations/{plain}"))
            .await
            .json()
            .get("q")
            .is_none()
    );
    // A model trained from it turns the tool: its rollout ends 30 degrees about z.
    let a = post_json(&t, "/api/models", json!({"demonstration_id": id})).await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let model = get(&t, &format!("/api/models/{}", a.json()["id"]))
        .await
        .json();
    let dmp = control::DmpModel::from_json(&model["dmp"].to_string()).unwrap();
    let o = dmp
        .orientation()
        .expect("the model learned the orientation");
    // The goal is the smoothed end (docs/control.md): within half a degree of the last sample.
    assert!(
        (o.goal().angle() - 30f64.to_radians()).abs() < 0.5f64.to_radians(),
        "{}",
        o.goal().angle()
    );

    // A run whose samples carry the orientation retrains into a model with orientation.
    let mut rec = recording("b1", 1, "cycle", true, None);
    for (i, s) in rec["samples"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .enumerate()
    {
        let r = nalgebra::UnitQuaternion::from_scaled_axis(
            control::Vec3::z() * (0.3 * (i as f64 / 2500.0)),
        );
        s["orientation"] = json!([r.w, r.i, r.j, r.k]);
    }
    let _bridge = FakeBridge::start(&t, "sim1", vec![rec], true);
    assert!(runs_reach(&t, 1).await, "the run is stored");
    let run = get(&t, "/api/runs").await.json()[0]["id"].as_i64().unwrap();
    let a = call(
        &t,
        "POST",
        &format!("/api/runs/{run}/retrain"),
        None,
        Body::empty(),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let model = get(&t, &format!("/api/models/{}", a.json()["id"]))
        .await
        .json();
    let dmp = control::DmpModel::from_json(&model["dmp"].to_string()).unwrap();
    assert!(
        dmp.orientation().is_some(),
        "retraining learned the run's orientation"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_demonstrations_are_refused_with_where_and_nothing_is_stored() {
    let t = setup().await;
    let good = "t,x,y,z\n".to_string()
        + &(0..40)
            .map(|i| format!("{},0.5,0.0,0.4\n", i as f64 * 0.01))
            .collect::<String>();
    let with_line = |line: usize, text: &str| {
        let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
        lines[line - 1] = text.to_string();
        lines.join("\n") + "\n"
    };
    let cases: Vec<(String, &str, StatusCode, &str)> = vec![
        (String::new(), "text/csv", StatusCode::BAD_REQUEST, "body"),
        (
            "t,x,y\n0,1,2\n".into(),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 1, z",
        ),
        (
            "t,x,y,z,w\n".into(),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 1, column 5",
        ),
        (
            with_line(5, "0.03,abc,0,0.4"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 5, x",
        ),
        (
            with_line(6, "0.04,0.5,NaN,0.4"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 6, y",
        ),
        (
            with_line(7, "0.05,0.5,0,inf"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 7, z",
        ),
        (
            with_line(8, "0.01,0.5,0,0.4"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 8",
        ),
        (
            with_line(9, "0.06,0.5,0,0.4"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 9",
        ),
        (
            with_line(10, "0.08,0.5,0"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 10",
        ),
        (
            with_line(11, "0.09,0.5,0,0.4,1"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 11",
        ),
        (
            with_line(12, "0.10,0.5,3.0,0.4"),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 12, y",
        ),
        (
            "t,x,y,z\n0,0.5,0,0.4\n0.1,0.5,0,0.4\n".into(),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "",
        ),
        // A quaternion of the wrong norm is named with its line.
        (
            good.replace("t,x,y,z\n", "t,x,y,z,qw,qx,qy,qz\n")
                .replace(",0.4\n", ",0.4,1,0,0,0\n")
                .replacen(",0.4,1,0,0,0\n", ",0.4,2,0,0,0\n", 3),
            "text/csv",
            StatusCode::UNPROCESSABLE_ENTITY,
            "line 2, qw,qx,qy,qz",
        ),
        (
            good.clone(),
            "text/plain",
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "Content-Type",
        ),
        (
            "{\"t\": [0, 1], \"p\": 3}".into(),
            "application/json",
            StatusCode::UNPROCESSABLE_ENTITY,
            "p",
        ),
        (
            "{\"t\": [0, 1], \"p\": [[0,0,0.5],[0,0,0.5]], \"colour\": 1}".into(),
            "application/json",
            StatusCode::UNPROCESSABLE_ENTITY,
            "",
        ),
        (
            "{\"t\": [0, 1".into(),
            "application/json",
            StatusCode::BAD_REQUEST,
            "body",
        ),
        (
            json!({"t": vec![0.0; 40], "p": vec![[0.5, 0.0, 0.4]; 40]}).to_string(),
            "application/json",
            StatusCode::UNPROCESSABLE_ENTITY,
            "",
        ),
        (
            json!({"t": (0..40).map(|_| 1.0).collect::<Vec<_>>(), "p": vec![[0.5, 0.0, 0.4]; 39]})
                .to_string(),
            "application/json",
            StatusCode::UNPROCESSABLE_ENTITY,
            "",
        ),
        (
            "x".repeat(1100 * 1024),
            "text/csv",
            StatusCode::PAYLOAD_TOO_LARGE,
            "body",
        ),
    ];
    for (body, ct, status, field) in cases {
        let a = call(&t, "POST", "/api/demonstrations", Some(ct), body.clone()).await;
        assert_eq!(
            a.status,
            status,
            "{ct} {:?}: {}",
            &body[..body.len().min(60)],
            String::from_utf8_lossy(&a.body)
        );
        let p = a.problem();
        assert!(!p["detail"].as_str().unwrap().is_empty());
        if !field.is_empty() {
            assert_eq!(p["field"], field, "{p}");
        }
    }
    // Zero duration: every time the same is caught as "not increasing"; one sample of 30
    // identical times too. A demonstration that spans 0 s cannot exist otherwise.
    let a = call(
        &t,
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        "t,x,y,z\n".to_string() + &"0,0.5,0,0.4\n".repeat(40),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        get(&t, "/api/demonstrations").await.json(),
        json!([]),
        "nothing was stored"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn models_train_record_their_source_and_refuse_bad_options() {
    let t = setup().await;
    let demo = upload(&t, 4.0).await;
    let a = post_json(&t, "/api/models", json!({"demonstration_id": demo})).await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let m = a.json();
    assert_eq!(m["version"], 1);
    assert_eq!(m["kernels"], 110);
    assert_eq!(m["demonstration_id"], demo);
    assert!((m["tau_s"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert!(m["rms_error"].as_f64().unwrap() < 1e-3, "{m}");
    let one = get(&t, &format!("/api/models/{}", m["id"])).await.json();
    assert_eq!(one["dmp"]["schema_version"], control::MODEL_SCHEMA_VERSION);
    assert!(
        control::DmpModel::from_json(&one["dmp"].to_string()).is_ok(),
        "the bridge can read it"
    );
    let a = post_json(
        &t,
        "/api/models",
        json!({"demonstration_id": demo, "kernels": 20, "smoothing_window": 0.05}),
    )
    .await;
    assert_eq!(a.status, StatusCode::CREATED);
    assert_eq!(a.json()["kernels"], 20);
    assert_eq!(a.json()["options"]["kernels"], 20);

    for (body, status, field) in [
        (
            json!({"demonstration_id": 999}),
            StatusCode::NOT_FOUND,
            "demonstration_id",
        ),
        (
            json!({"demonstration_id": demo, "kernels": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "kernels",
        ),
        (
            json!({"demonstration_id": demo, "a_z": -1.0}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "a_z",
        ),
        (
            json!({"demonstration_id": demo, "kernels": "many"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "kernels",
        ),
        (
            json!({"demonstration_id": demo, "smoothing_window": 5.0}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "smoothing_window",
        ),
        (json!({"demo": demo}), StatusCode::UNPROCESSABLE_ENTITY, ""),
        (json!([1, 2]), StatusCode::UNPROCESSABLE_ENTITY, ""),
    ] {
        let a = post_json(&t, "/api/models", body.clone()).await;
        assert_eq!(
            a.status,
            status,
            "{body}: {}",
            String::from_utf8_lossy(&a.body)
        );
        let p = a.problem();
        if !field.is_empty() {
            assert_eq!(p["field"], field, "{p}");
        }
    }
    let a = call(
        &t,
        "POST",
        "/api/models",
        Some("text/csv"),
        "demonstration_id=1",
    )
    .await;
    assert_eq!(a.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let a = call(&t, "POST", "/api/models", Some("application/json"), "").await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    assert_eq!(
        get(&t, "/api/models")
            .await
            .json()
            .as_array()
            .unwrap()
            .len(),
        2,
        "only the good ones"
    );
    // A demonstration a model was trained from stays.
    let a = call(
        &t,
        "DELETE",
        &format!("/api/demonstrations/{demo}"),
        None,
        Body::empty(),
    )
    .await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    a.problem();
    for bad in ["/api/models/0", "/api/models/abc", "/api/models/77"] {
        let a = get(&t, bad).await;
        assert_eq!(a.status, StatusCode::NOT_FOUND, "{bad}");
        a.problem();
    }
}

/// A synthetic recording: idle, then a 2 s movement in which k dips (the user pushed).
fn recording(
    bridge: &str,
    cycle: u64,
    kind: &str,
    with_movement: bool,
    gap_at: Option<u64>,
) -> Value {
    let mut samples = Vec::new();
    let moving = if kind == "teach" { "teach" } else { "running" };
    for i in 0..2500u64 {
        if gap_at == Some(i) {
            continue;
        }
        let t = i as f64 * 0.001;
        let mode = if with_movement && (200..2200).contains(&i) {
            moving
        } else {
            "idle"
        };
        let s = (i as f64 - 200.0).clamp(0.0, 2000.0) / 2000.0;
        let k = if (800..1200).contains(&i) {
            400.0
        } else {
            2000.0
        };
        let push = k < 1000.0;
        samples.push(contract::Sample {
            seq: 10_000 + i,
            mode: mode.parse().unwrap(),
            t,
            stamp_ns: 1_700_000_000_000_000_000u64 + i * 1_000_000,
            cycle,
            x: 1.0 - s,
            tau: 2.0 + s,
            xi: 0.0,
            k,
            beta: 1.0,
            tank: 5.0 - s,
            p: [0.5, 0.2 * s, 0.4],
            p_d: [0.5, 0.2 * s, 0.41],
            v_d: [0.0, 0.1, 0.0],
            v: [0.0, 0.1, 0.0],
            f_ext: [0.0, if push { 12.0 } else { 0.5 }, 0.0],
            f: [0.0, if push { 7.0 } else { 0.0 }, 0.0],
            err: 0.01,
            uc_norm: 1.0,
            f_c: [0.0, 0.0, 0.0],
            q: Some([0.0, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0]),
            ..contract::Sample::default()
        });
    }
    serde_json::to_value(contract::Recording {
        bridge: bridge.into(),
        cycle,
        kind: kind.parse().unwrap(),
        complete: true,
        dropped: 0,
        model: None,
        samples,
    })
    .unwrap()
}

/// Plays a bridge on the server's own Zenoh session: a liveliness token, `cycles/*` and
/// `cmd/*` queryables answering from `answer`, and `events`.
struct FakeBridge {
    _token: zenoh::liveliness::LivelinessToken,
    _queryable: zenoh::query::Queryable<()>,
    session: zenoh::Session,
    robot: String,
    /// The `cmd/acknowledge` payloads received.
    acks: std::sync::Arc<std::sync::Mutex<Vec<Value>>>,
    /// The queries a bridge that does not answer holds unanswered (until it is dropped).
    _held: std::sync::Arc<std::sync::Mutex<Vec<zenoh::query::Query>>>,
}

impl FakeBridge {
    fn start(t: &T, robot: &str, recordings: Vec<Value>, answer_commands: bool) -> Self {
        let session = t.state.robots.session().clone();
        let prefix = format!("phri/{robot}/");
        let acks = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let acked = acks.clone();
        let held = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let holding = held.clone();
        let queryable = session
            .declare_queryable(format!("phri/{robot}/**"))
            .callback(move |q| {
                let key = q
                    .key_expr()
                    .as_str()
                    .strip_prefix(&prefix)
                    .unwrap_or("")
                    .to_string();
                if key == "cycles/index" {
                    let index = contract::RecordingIndex {
                        bridge: recordings
                            .first()
                            .map_or("b".into(), |r| r["bridge"].as_str().unwrap().into()),
                        cycles: recordings
                            .iter()
                            .map(|r| contract::RecordingEntry {
                                bridge: r["bridge"].as_str().unwrap().into(),
                                acknowledged: false,
                                cycle: r["cycle"].as_u64().unwrap(),
                                kind: r["kind"].as_str().unwrap().parse().unwrap(),
                                complete: true,
                                samples: r["samples"].as_array().unwrap().len(),
                            })
                            .collect(),
                    };
                    let _ = q
                        .reply(q.key_expr().clone(), serde_json::to_string(&index).unwrap())
                        .wait();
                } else if let Some(n) = key.strip_prefix("cycles/") {
                    if let Some(r) = recordings
                        .iter()
                        .find(|r| r["cycle"].as_u64().map(|c| c.to_string()).as_deref() == Some(n))
                    {
                        let _ = q.reply(q.key_expr().clone(), r.to_string()).wait();
                    }
                } else if key == "cmd/acknowledge" {
                    let body: Value = q
                        .payload()
                        .and_then(|p| serde_json::from_slice(&p.to_bytes()).ok())
                        .unwrap_or(Value::Null);
                    acked.lock().unwrap().push(body);
                    let _ = q.reply(q.key_expr().clone(), "{\"ok\":true}").wait();
                } else if answer_commands {
                    let _ = q.reply(q.key_expr().clone(), "{\"ok\":true}").wait();
                } else {
                    // A robot that does not answer: the query is held, unanswered, past any
                    // timeout of the asker's.
                    holding.lock().unwrap().push(q);
                }
            })
            .wait()
            .unwrap();
        // Alive once it can answer, as the real bridge.
        let token = session
            .liveliness()
            .declare_token(format!("phri/{robot}/alive"))
            .wait()
            .unwrap();
        FakeBridge {
            _token: token,
            _queryable: queryable,
            session,
            robot: robot.to_string(),
            acks,
            _held: held,
        }
    }

    fn state(&self, mode: &str) {
        self.session
            .put(
                format!("phri/{}/state", self.robot),
                json!({"seq": 1, "mode": mode, "t": 0.1}).to_string(),
            )
            .wait()
            .unwrap();
    }

    fn recording_ready(&self, cycle: u64) {
        self.announce("b1", cycle);
    }

    /// Announces `bridge`'s recording `cycle` on the robot's events.
    fn announce(&self, bridge: &str, cycle: u64) {
        self.session
            .put(format!("phri/{}/events", self.robot), json!({"event": "recording_ready", "bridge": bridge, "cycle": cycle, "kind": "cycle", "samples": 2500}).to_string())
            .wait()
            .unwrap();
    }

    /// How many times the server acknowledged recording `cycle`.
    fn acks_of(&self, cycle: u64) -> usize {
        self.acks
            .lock()
            .unwrap()
            .iter()
            .filter(|a| a["cycle"] == cycle)
            .count()
    }
}

/// Whether the server holds `n` runs within 30 s.
async fn runs_reach(t: &T, n: usize) -> bool {
    wait_for(Duration::from_secs(30), async || {
        get(t, "/api/runs").await.json().as_array().unwrap().len() == n
    })
    .await
}

async fn wait_for(limit: Duration, mut f: impl AsyncFnMut() -> bool) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if f().await {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

#[tokio::test(flavor = "multi_thread")]
async fn runs_are_stored_summarised_traced_recorded_and_retrained_from() {
    let t = setup().await;
    // Cycle 1 is kept by the bridge before the server sees it (catch-up); cycle 2 announced.
    let bridge = FakeBridge::start(
        &t,
        "sim1",
        vec![
            recording("b1", 1, "cycle", true, Some(1500)),
            recording("b1", 2, "cycle", true, None),
            recording("b1", 3, "cycle", false, None),
        ],
        true,
    );
    assert!(
        runs_reach(&t, 3).await,
        "catch-up stores what the bridge kept"
    );
    // Announced again: the server takes the announcement (it acknowledges a run it already
    // holds, the positive control) and stores nothing twice.
    let acked = bridge.acks_of(2);
    bridge.recording_ready(2);
    assert!(
        wait_for(Duration::from_secs(30), async || bridge.acks_of(2) > acked).await,
        "the second announcement of cycle 2 was taken"
    );
    let runs = get(&t, "/api/runs").await.json();
    assert_eq!(runs.as_array().unwrap().len(), 3, "stored once: {runs}");
    let r1 = runs
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["cycle"] == 1)
        .unwrap()
        .clone();
    assert_eq!(r1["robot"], "sim1");
    assert_eq!(r1["bridge"], "b1");
    assert_eq!(r1["samples"], 2499);
    assert_eq!(r1["gaps"], 1);
    assert!(r1["intervened"].as_bool().unwrap());
    assert_eq!(r1["min_k"], 400.0);
    assert!((r1["peak_force"].as_f64().unwrap() - 12.0).abs() < 1e-9);
    assert!((r1["duration"].as_f64().unwrap() - 1.999).abs() < 1e-6);
    assert!((r1["final_tau"].as_f64().unwrap() - 2.9995).abs() < 1e-3);
    let id = r1["id"].as_i64().unwrap();

    let csv = get(&t, &format!("/api/runs/{id}/trace")).await;
    assert_eq!(csv.content_type, "text/csv");
    let text = String::from_utf8(csv.body).unwrap();
    assert!(text.starts_with("seq,mode,t,x,tau,xi,k,beta,tank,p_x,p_y,p_z,pd_x"));
    assert_eq!(text.lines().count(), 2500);
    // The orientation's columns, empty where the robot reported no orientation.
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        format!("seq,mode,{}", contract::TRACE_COLUMNS.join(","))
    );
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |c: &str| {
        2 + contract::TRACE_COLUMNS
            .iter()
            .position(|n| *n == c)
            .unwrap()
    };
    assert_eq!(row.len(), 2 + contract::TRACE_COLUMNS.len());
    for c in ["q_w", "q_z", "qd_w", "qd_z"] {
        assert_eq!(row[at(c)], "", "{c}");
    }
    assert_eq!((row[at("k_r")], row[at("mh_x")]), ("0", "0"));
    let js = get(&t, &format!("/api/runs/{id}/trace?format=json"))
        .await
        .json();
    assert_eq!(js.as_array().unwrap().len(), 2499);
    let a = get(&t, &format!("/api/runs/{id}/trace?format=xml")).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "format");

    let mcap = get(&t, &format!("/api/runs/{id}/mcap")).await;
    assert_eq!(mcap.status, StatusCode::OK);
    assert_eq!(&mcap.body[..8], b"\x89MCAP0\r\n");
    let path = t.state.runs_dir.join("mcap-check.mcap");
    std::fs::write(&path, &mcap.body).unwrap();
    let states = server::record::read_states(&path).unwrap();
    assert_eq!(states.len(), 2499);
    assert!(states.windows(2).all(|w| w[1].seq > w[0].seq));

    // Retrain: the executed path becomes the next model, its duration tau_s.
    let a = call(
        &t,
        "POST",
        &format!("/api/runs/{id}/retrain"),
        None,
        Body::empty(),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let m = a.json();
    assert_eq!(m["run_id"], id);
    assert!((m["tau_s"].as_f64().unwrap() - 1.999).abs() < 1e-6);
    let a = post_json(
        &t,
        &format!("/api/runs/{id}/retrain"),
        json!({"kernels": 0}),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "kernels");
    // A demonstration from the run.
    let a = post_json(&t, "/api/demonstrations/from-run", json!({"run_id": id})).await;
    assert_eq!(a.status, StatusCode::CREATED);
    assert_eq!(a.json()["source"], "run");
    assert_eq!(a.json()["run_id"], id);
    // A run with no movement cannot be learnt from.
    let r3 = runs
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["cycle"] == 3)
        .unwrap()["id"]
        .as_i64()
        .unwrap();
    let a = call(
        &t,
        "POST",
        &format!("/api/runs/{r3}/retrain"),
        None,
        Body::empty(),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        a.problem()["detail"]
            .as_str()
            .unwrap()
            .contains("no executed trajectory")
    );
    let a = call(&t, "POST", "/api/runs/4242/retrain", None, Body::empty()).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    assert_eq!(
        get(&t, "/api/models")
            .await
            .json()
            .as_array()
            .unwrap()
            .len(),
        1
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn robot_commands_validate_first_time_out_and_refuse_when_busy() {
    let t = setup().await;
    assert_eq!(get(&t, "/api/robots").await.json(), json!([]));
    let a = get(&t, "/api/robots/nobody/gains").await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    assert!(
        a.problem()["detail"]
            .as_str()
            .unwrap()
            .contains("not connected")
    );
    let a = get(&t, "/api/robots/bad%20id/gains").await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    // Out-of-range and mistyped gains are refused before any robot is asked.
    let mut gains = serde_json::to_value(control::ControllerParams::default()).unwrap();
    gains["stiffness"]["k_max"] = json!(-3.0);
    let a = call(
        &t,
        "PUT",
        "/api/robots/nobody/gains",
        Some("application/json"),
        gains.to_string(),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "stiffness.k_max");
    gains["stiffness"]["k_max"] = json!("stiff");
    let a = call(
        &t,
        "PUT",
        "/api/robots/nobody/gains",
        Some("application/json"),
        gains.to_string(),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "stiffness.k_max");
    let a = post_json(
        &t,
        "/api/robots/nobody/virtual-force",
        json!({"force": [0.0, 500.0, 0.0]}),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "force[1]");
    let a = post_json(&t, "/api/robots/nobody/teach", json!({"action": "dance"})).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);

    // A robot that never answers: 504 with a message.
    let _mute = FakeBridge::start(&t, "mute", vec![], false);
    assert!(
        wait_for(Duration::from_secs(30), async || get(&t, "/api/robots")
            .await
            .json()
            .as_array()
            .unwrap()
            .len()
            == 1)
        .await
    );
    // A remote operator's force: one sample on the robot's `teleop`, numbered upwards and
    // stamped now (docs/teleop.md); a bad one never leaves.
    let sent = std::sync::Arc::new(std::sync::Mutex::new(Vec::<Value>::new()));
    let seen = sent.clone();
    let _sub = t
        .state
        .robots
        .session()
        .declare_subscriber("phri/mute/teleop")
        .callback(move |s| {
            let v = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            seen.lock().unwrap().push(v);
        })
        .await
        .unwrap();
    let send = async |f: f64| {
        let a = post_json(
            &t,
            "/api/robots/mute/teleop",
            json!({"force": [f, 0.0, 0.0]}),
        )
        .await;
        assert_eq!(a.status, StatusCode::OK, "{:?}", a.json());
    };
    send(1.5).await;
    send(-2.5).await;
    let a = post_json(
        &t,
        "/api/robots/mute/teleop",
        json!({"force": [0.0, 0.0, 1e4]}),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "force[2]");
    // The positive control: a good sample after the bad one arrives, and the server's
    // samples arrive in order, so the bad one would have come before it.
    send(3.5).await;
    assert!(
        wait_for(Duration::from_secs(30), async || sent.lock().unwrap().len()
            >= 3)
        .await
    );
    let got = sent.lock().unwrap().clone();
    assert_eq!(got.len(), 3, "{got:?}");
    assert_eq!(got[0]["force"], json!([1.5, 0.0, 0.0]));
    assert_eq!(got[1]["force"], json!([-2.5, 0.0, 0.0]));
    assert_eq!(got[2]["force"], json!([3.5, 0.0, 0.0]));
    assert!(got[1]["seq"].as_u64() > got[0]["seq"].as_u64());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as f64;
    assert!((now - got[1]["stamp_ns"].as_f64().unwrap()).abs() < 5e9);
    let a = post_json(
        &t,
        "/api/robots/nobody/teleop",
        json!({"force": [1.0, 0.0, 0.0]}),
    )
    .await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);

    let a = get(&t, "/api/robots/mute/gains").await;
    assert_eq!(a.status, StatusCode::GATEWAY_TIMEOUT);
    let detail = a.problem()["detail"].as_str().unwrap().to_string();
    assert!(
        detail.contains("did not answer within 1500 ms: the command may have been applied"),
        "{detail}"
    );

    // A robot whose token is there and no queryable: each query ends at once with no reply
    // (as zenoh#2767's stale route does); it is asked again until the timeout, and the error
    // says no bridge took it.
    let session = t.state.robots.session().clone();
    let _ghost = session
        .liveliness()
        .declare_token("phri/ghost/alive")
        .await
        .unwrap();
    assert!(
        wait_for(Duration::from_secs(30), async || t
            .state
            .robots
            .alive(&"ghost".parse().unwrap()))
        .await
    );
    let a = get(&t, "/api/robots/ghost/gains").await;
    assert_eq!(a.status, StatusCode::GATEWAY_TIMEOUT);
    let detail = a.problem()["detail"].as_str().unwrap().to_string();
    assert!(
        detail.contains("could not be reached for 1500 ms") && detail.contains("no bridge took"),
        "{detail}"
    );
    // A queryable that appears while the query is asked again answers it.
    let late: contract::RobotId = "late".parse().unwrap();
    let appear = {
        let session = session.clone();
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(200)).await;
            session
                .declare_queryable("phri/late/cmd/gains")
                .callback(|q| {
                    let _ = q.reply(q.key_expr().clone(), "{\"late\":true}").wait();
                })
                .await
                .unwrap()
        })
    };
    let answer = t
        .state
        .robots
        .query_with(
            &late,
            contract::Topic::Command(contract::Command::Gains),
            None,
            Duration::from_secs(20),
        )
        .await;
    assert_eq!(answer, Ok("{\"late\":true}".to_string()));
    drop(appear.await.unwrap());

    // A robot in the middle of a cycle: a new one is refused and its model is left alone.
    let demo = upload(&t, 2.0).await;
    let model = post_json(&t, "/api/models", json!({"demonstration_id": demo}))
        .await
        .json()["id"]
        .as_i64()
        .unwrap();
    let busy = FakeBridge::start(&t, "busy", vec![], true);
    busy.state("running");
    assert!(
        wait_for(Duration::from_secs(30), async || get(
            &t,
            "/api/robots/busy"
        )
        .await
        .json()["mode"]
            == "running")
        .await
    );
    let a = post_json(&t, "/api/robots/busy/cycles", json!({"model_id": model})).await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    assert!(a.problem()["detail"].as_str().unwrap().contains("running"));
    assert_eq!(
        get(&t, "/api/robots/busy").await.json()["model_id"],
        Value::Null,
        "model untouched"
    );
    let a = post_json(&t, "/api/robots/busy/cycles", json!({"model_id": 999})).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND);
    assert_eq!(a.problem()["field"], "model_id");
    // Idle: the cycle starts and the server remembers the model.
    busy.state("idle");
    assert!(
        wait_for(Duration::from_secs(30), async || get(
            &t,
            "/api/robots/busy"
        )
        .await
        .json()["mode"]
            == "idle")
        .await
    );
    let a = post_json(&t, "/api/robots/busy/cycles", json!({"model_id": model})).await;
    assert_eq!(
        a.status,
        StatusCode::ACCEPTED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert_eq!(get(&t, "/api/robots/busy").await.json()["model_id"], model);
}

#[tokio::test(flavor = "multi_thread")]
async fn settings_toggle_auto_retrain() {
    let t = setup().await;
    assert_eq!(
        get(&t, "/api/settings").await.json(),
        json!({"auto_retrain": false})
    );
    let a = call(
        &t,
        "PUT",
        "/api/settings",
        Some("application/json"),
        json!({"auto_retrain": true}).to_string(),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(
        get(&t, "/api/settings").await.json(),
        json!({"auto_retrain": true})
    );
    let a = call(
        &t,
        "PUT",
        "/api/settings",
        Some("application/json"),
        json!({"auto_retrain": "yes"}).to_string(),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "auto_retrain");
}

#[tokio::test(flavor = "multi_thread")]
async fn auto_retrain_learns_and_loads_the_next_model_after_an_intervention() {
    let t = setup().await;
    let a = call(
        &t,
        "PUT",
        "/api/settings",
        Some("application/json"),
        json!({"auto_retrain": true}).to_string(),
    )
    .await;
    assert_eq!(a.status, StatusCode::OK);
    // Cycle 1 with a push, cycle 2 without: only the first is learnt from.
    let mut calm = recording("b7", 2, "cycle", true, None);
    for s in calm["samples"].as_array_mut().unwrap() {
        s["f"] = json!([0.0, 0.0, 0.0]);
    }
    let bridge = FakeBridge::start(
        &t,
        "auto",
        vec![recording("b7", 1, "cycle", true, None), calm],
        true,
    );
    assert!(runs_reach(&t, 2).await);
    assert!(
        wait_for(Duration::from_secs(30), async || !get(&t, "/api/models")
            .await
            .json()
            .as_array()
            .unwrap()
            .is_empty())
        .await
    );
    // The ingest takes one job at a time: once a later announcement is acknowledged, cycle
    // 2's job has ended, its decision not to learn included (the positive control of the
    // single model below).
    let acked = bridge.acks_of(1);
    bridge.announce("b7", 1);
    assert!(wait_for(Duration::from_secs(30), async || bridge.acks_of(1) > acked).await);
    let runs = get(&t, "/api/runs").await.json();
    let pushed = runs
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["cycle"] == 1)
        .unwrap()
        .clone();
    assert!(pushed["intervened"].as_bool().unwrap());
    assert!(
        !runs
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["cycle"] == 2)
            .unwrap()["intervened"]
            .as_bool()
            .unwrap()
    );
    let models = get(&t, "/api/models").await.json();
    assert_eq!(models.as_array().unwrap().len(), 1, "{models}");
    assert_eq!(models[0]["run_id"], pushed["id"]);
    // ... and it was loaded onto the robot for its next cycle.
    assert!(
        wait_for(Duration::from_secs(30), async || get(
            &t,
            "/api/robots/auto"
        )
        .await
        .json()["model_id"]
            == models[0]["id"])
        .await
    );
}

/// A request with extra headers, from `from`, with the token or not.
async fn call_with(
    t: &T,
    from: [u8; 4],
    method: &str,
    uri: &str,
    headers: &[(&str, &str)],
    body: &str,
    token: Option<&str>,
) -> (Answer, axum::http::HeaderMap) {
    send(
        t,
        from,
        method,
        uri,
        headers,
        Body::from(body.to_string()),
        token,
    )
    .await
}

#[tokio::test(flavor = "multi_thread")]
async fn a_ticket_opens_one_get_of_its_path_once() {
    let t = setup().await;
    let ticket = |path: &'static str| {
        let t = &t;
        async move {
            let a = post_json(t, "/api/tickets", json!({ "path": path })).await;
            assert_eq!(
                a.status,
                StatusCode::CREATED,
                "{}",
                String::from_utf8_lossy(&a.body)
            );
            assert_eq!(a.json()["expires_in_s"], 30);
            a.json()["ticket"].as_str().unwrap().to_string()
        }
    };
    let off = [10, 1, 2, 3];
    let k = ticket("/api/demonstrations").await;
    let a = get_from(&t, off, &format!("/api/demonstrations?ticket={k}")).await;
    assert_eq!(a.status, StatusCode::OK, "a ticket stands for the token");
    let a = get_from(&t, off, &format!("/api/demonstrations?ticket={k}")).await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED, "used up");
    assert_eq!(a.problem()["field"], "ticket");
    let k = ticket("/api/models").await;
    let a = get_from(&t, off, &format!("/api/demonstrations?ticket={k}")).await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED, "another path");
    let k = ticket("/api/settings").await;
    let (a, _) = call_with(
        &t,
        off,
        "PUT",
        &format!("/api/settings?ticket={k}"),
        &[("content-type", "application/json")],
        r#"{"auto_retrain": true}"#,
        None,
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::UNAUTHORIZED,
        "tickets open reads only"
    );
    let a = post_json(
        &t,
        "/api/tickets",
        json!({ "path": "https://elsewhere/api/x" }),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["field"], "path");
    let a = call_from(
        &t,
        off,
        "POST",
        "/api/tickets",
        Some("application/json"),
        r#"{"path": "/api/runs"}"#,
        None,
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::UNAUTHORIZED,
        "a ticket needs the token"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn other_hosts_and_other_origins_are_refused() {
    let t = setup_with(|c| c.http.allowed_hosts = vec!["robots.lab:8080".into()]).await;
    let lo = [127, 0, 0, 1];
    for (host, ok) in [
        ("127.0.0.1:8080", true),
        ("localhost:8080", true),
        ("[::1]:8080", true),
        ("robots.lab:8080", true),
        ("rebound.example:8080", false),
        ("robots.lab.example:8080", false),
    ] {
        let (a, _) = call_with(&t, lo, "GET", "/api/runs", &[("host", host)], "", None).await;
        if ok {
            assert_eq!(a.status, StatusCode::OK, "{host}");
        } else {
            assert_eq!(a.status, StatusCode::FORBIDDEN, "{host}: DNS rebinding");
            let p = a.problem();
            assert_eq!(p["field"], "Host");
            assert!(p["detail"].as_str().unwrap().contains("http.allowed_hosts"));
        }
    }
    let body = r#"{"auto_retrain": true}"#;
    for (origin, ok) in [
        (None, true),
        (Some("http://127.0.0.1:8080"), true),
        (Some("http://evil.example"), false),
        (Some("null"), false),
        (Some("http://127.0.0.1:9999"), false),
    ] {
        let mut h = vec![
            ("host", "127.0.0.1:8080"),
            ("content-type", "application/json"),
        ];
        if let Some(o) = origin {
            h.push(("origin", o));
        }
        let (a, _) = call_with(&t, lo, "PUT", "/api/settings", &h, body, Some(TOKEN)).await;
        if ok {
            assert_eq!(a.status, StatusCode::OK, "{origin:?}");
        } else {
            assert_eq!(
                a.status,
                StatusCode::FORBIDDEN,
                "{origin:?}: a cross-site request"
            );
            assert_eq!(a.problem()["field"], "Origin");
        }
    }
    assert_eq!(
        get(&t, "/api/settings").await.json()["auto_retrain"],
        true,
        "only the same-origin requests changed it"
    );
    // The stream's upgrade is checked the same way, before anything else.
    let (a, _) = call_with(
        &t,
        lo,
        "GET",
        "/api/robots/lwr/stream",
        &[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://evil.example"),
            ("upgrade", "websocket"),
            ("connection", "upgrade"),
        ],
        "",
        None,
    )
    .await;
    assert_eq!(a.status, StatusCode::FORBIDDEN);
    assert_eq!(a.problem()["field"], "Origin");
}

#[tokio::test(flavor = "multi_thread")]
async fn every_answer_forbids_frames_and_foreign_scripts() {
    let t = setup().await;
    for path in [
        "/",
        "/api/health",
        "/api/docs",
        "/api/nothing-here",
        "/api/runs",
    ] {
        let (_, h) = call_with(&t, [127, 0, 0, 1], "GET", path, &[], "", None).await;
        let csp = h.get("content-security-policy").unwrap().to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'"), "{path}: {csp}");
        assert!(
            csp.contains("script-src 'self'") && !csp.contains("script-src 'self' 'unsafe"),
            "{csp}"
        );
        assert_eq!(h.get("x-frame-options").unwrap(), "DENY", "{path}");
        assert_eq!(h.get("x-content-type-options").unwrap(), "nosniff");
    }
    // The reference page has no inline script for the CSP to refuse.
    let html = String::from_utf8(get(&t, "/api/docs").await.body).unwrap();
    assert!(
        !html.contains("<script>") && html.contains("src=\"docs.js\""),
        "{html}"
    );
    let js = get(&t, "/api/docs.js").await;
    assert_eq!(js.status, StatusCode::OK);
    assert!(js.content_type.starts_with("text/javascript"));
}

#[tokio::test(flavor = "multi_thread")]
async fn limits_refuse_with_the_key_named() {
    let t = setup_with(|c| {
        c.limits.demonstration_samples = 1000;
        c.limits.kernels = 50;
    })
    .await;
    // 1.5 s at 1 kHz: over the 1000 samples.
    let a = call(
        &t,
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        demo_csv(1.5),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["limit"], "limits.demonstration_samples");
    assert_eq!(
        get(&t, "/api/demonstrations").await.json(),
        json!([]),
        "nothing stored"
    );
    let id = upload(&t, 0.9).await;
    let a = post_json(
        &t,
        "/api/models",
        json!({"demonstration_id": id, "kernels": 51}),
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    let p = a.problem();
    assert_eq!(
        (p["limit"].as_str(), p["field"].as_str()),
        (Some("limits.kernels"), Some("kernels"))
    );
    let a = call(
        &t,
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        "x".repeat(1100 * 1024),
    )
    .await;
    assert_eq!(a.problem()["limit"], "http.body_limit");
    let a = get(&t, "/api/robots/lwr/stream?hz=251").await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.problem()["limit"], "limits.stream_hz");
    assert_eq!(
        get(&t, "/api/models").await.json(),
        json!([]),
        "no model stored"
    );

    let long = setup_with(|c| c.limits.demonstration_duration_s = 1.0).await;
    let a = call(
        &long,
        "POST",
        "/api/demonstrations",
        Some("text/csv"),
        demo_csv(1.5),
    )
    .await;
    assert_eq!(a.problem()["limit"], "limits.demonstration_duration_s");
}

#[tokio::test(flavor = "multi_thread")]
async fn training_past_its_time_is_cancelled_and_stores_nothing() {
    // A deadline already past: the worker stops at its first check, whatever the machine.
    let t = setup_with(|c| c.limits.training_s = 0.0).await;
    let id = upload(&t, 2.0).await;
    let a = post_json(&t, "/api/models", json!({"demonstration_id": id})).await;
    assert_eq!(a.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(a.problem()["limit"], "limits.training_s");
    assert_eq!(get(&t, "/api/models").await.json(), json!([]));
}

/// A session's cookie (`name=value`), signed in from loopback with the token.
async fn sign_in(t: &T) -> String {
    let (a, h) = send(
        t,
        [127, 0, 0, 1],
        "POST",
        "/api/session",
        &[],
        Body::empty(),
        Some(TOKEN),
    )
    .await;
    assert_eq!(a.status, StatusCode::CREATED);
    h[header::SET_COOKIE].to_str().unwrap().to_string()
}

/// A request from another address carrying `cookie` and no token.
async fn with_cookie(
    t: &T,
    cookie: &str,
    method: &str,
    uri: &str,
    body: &'static str,
) -> (Answer, axum::http::HeaderMap) {
    let headers = [("cookie", cookie), ("content-type", "application/json")];
    send(t, [10, 0, 0, 2], method, uri, &headers, body.into(), None).await
}

#[tokio::test(flavor = "multi_thread")]
async fn a_browser_session_stands_for_the_token_until_it_expires_or_ends() {
    let t = setup_with(|c| {
        c.http.open_reads_on_loopback = false;
        c.http.session_s = 3600;
    })
    .await;
    let set = sign_in(&t).await;
    for attribute in ["HttpOnly", "SameSite=Strict", "Path=/", "Max-Age=3600"] {
        assert!(set.contains(attribute), "{set}");
    }
    assert!(
        !set.contains("Secure"),
        "no Secure without TLS (a browser would drop it): {set}"
    );
    let id = set.split(';').next().unwrap();
    let settings = r#"{"auto_retrain": false}"#;
    // From another address, with the cookie only: reads and mutations pass; a forged one not.
    assert_eq!(
        with_cookie(&t, id, "GET", "/api/runs", "").await.0.status,
        StatusCode::OK
    );
    assert_eq!(
        with_cookie(&t, id, "PUT", "/api/settings", settings)
            .await
            .0
            .status,
        StatusCode::OK
    );
    assert_eq!(
        with_cookie(&t, id, "GET", "/api/session", "")
            .await
            .0
            .status,
        StatusCode::OK
    );
    let forged = with_cookie(&t, "phri_session=00ff", "GET", "/api/runs", "")
        .await
        .0;
    assert_eq!(forged.status, StatusCode::UNAUTHORIZED);
    // Past its lifetime it is refused, and says so: one opened with no lifetime left.
    let spent = format!(
        "{}={}",
        server::api::SESSION_COOKIE,
        t.state.sessions.open(Duration::ZERO).unwrap()
    );
    let (a, _) = with_cookie(&t, &spent, "PUT", "/api/settings", settings).await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED);
    assert!(
        a.problem()["detail"].as_str().unwrap().contains("expired"),
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    // Signing out ends a valid one and clears its cookie.
    let set = sign_in(&t).await;
    let id = set.split(';').next().unwrap();
    let (a, h) = with_cookie(&t, id, "DELETE", "/api/session", "").await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    assert!(
        h[header::SET_COOKIE]
            .to_str()
            .unwrap()
            .contains("Max-Age=0")
    );
    assert_eq!(
        with_cookie(&t, id, "GET", "/api/runs", "").await.0.status,
        StatusCode::UNAUTHORIZED
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn trainings_past_the_limit_are_answered_429_with_retry_after() {
    use std::sync::atomic::Ordering;
    let t = setup_with(|c| c.limits.trainings = 2).await;
    let id = upload(&t, 1.0).await;
    // Two trainings hold both slots (as two long ones would, whatever the machine's speed).
    t.state.trainings.store(2, Ordering::Release);
    let body = json!({"demonstration_id": id}).to_string();
    let headers = [("content-type", "application/json")];
    let (a, h) = send(
        &t,
        [127, 0, 0, 1],
        "POST",
        "/api/models",
        &headers,
        body.clone().into(),
        Some(TOKEN),
    )
    .await;
    assert_eq!(a.status, StatusCode::TOO_MANY_REQUESTS);
    assert_eq!(a.problem()["limit"], "limits.trainings");
    assert_eq!(
        h.get(header::RETRY_AFTER).map(|v| v.to_str().unwrap()),
        Some("1")
    );
    assert_eq!(
        get(&t, "/api/models").await.json(),
        json!([]),
        "nothing stored"
    );
    // The server answers everything else meanwhile.
    assert_eq!(get(&t, "/api/health").await.status, StatusCode::OK);
    assert_eq!(
        t.state.trainings.load(Ordering::Acquire),
        2,
        "a refusal takes no slot"
    );
    // One slot free: the next training runs, and gives its slot back.
    t.state.trainings.store(1, Ordering::Release);
    let (a, _) = send(
        &t,
        [127, 0, 0, 1],
        "POST",
        "/api/models",
        &headers,
        body.into(),
        Some(TOKEN),
    )
    .await;
    assert_eq!(
        a.status,
        StatusCode::CREATED,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert_eq!(t.state.trainings.load(Ordering::Acquire), 1);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_run_names_the_model_the_bridge_ran_and_every_stored_run_is_acknowledged() {
    let t = setup().await;
    let demo = upload(&t, 2.0).await;
    let train = |kernels: u64| {
        let t = &t;
        async move {
            let a = post_json(
                t,
                "/api/models",
                json!({"demonstration_id": demo, "kernels": kernels}),
            )
            .await;
            assert_eq!(a.status, StatusCode::CREATED);
            a.json()["id"].as_i64().unwrap()
        }
    };
    let (a, b) = (train(30).await, train(40).await);
    // The bridge's fingerprint: of the model as it parses and re-writes what it was sent.
    let dmp = get(&t, &format!("/api/models/{a}")).await.json()["dmp"].clone();
    let sent = serde_json::to_string(&dmp).unwrap();
    let ran = control::DmpModel::from_json(&sent).unwrap().to_json();
    let mut with_a = recording("b9", 1, "cycle", true, None);
    with_a["model"] = json!(contract::ModelFingerprint::of_json(&ran).to_string());
    let mut unknown = recording("b9", 2, "cycle", true, None);
    unknown["model"] = json!("0123456789abcdef");
    let plain = recording("b9", 3, "cycle", true, None);
    let bridge = FakeBridge::start(&t, "fp1", vec![with_a, unknown, plain], true);
    assert!(runs_reach(&t, 3).await);
    let runs = get(&t, "/api/runs").await.json();
    let model_of = |c: u64| {
        runs.as_array()
            .unwrap()
            .iter()
            .find(|r| r["cycle"] == c)
            .unwrap()["model_id"]
            .clone()
    };
    assert_eq!(
        model_of(1),
        json!(a),
        "the model it ran, not the newest ({b})"
    );
    assert_eq!(model_of(2), Value::Null, "a model this server never stored");
    assert_eq!(model_of(3), Value::Null);
    assert!(
        wait_for(Duration::from_secs(30), async || bridge
            .acks
            .lock()
            .unwrap()
            .len()
            >= 3)
        .await,
        "each stored run acknowledged"
    );
    let acks = bridge.acks.lock().unwrap().clone();
    for c in 1..=3u64 {
        assert!(
            acks.contains(&json!({"bridge": "b9", "cycle": c})),
            "{acks:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn colliding_file_names_never_overwrite_a_run() {
    let t = setup().await;
    // "x-y" recorded by "z" and "x" recorded by "y-z": both clean to x-y-z-000001.mcap.
    let _one = FakeBridge::start(
        &t,
        "x-y",
        vec![recording("z", 1, "cycle", true, None)],
        true,
    );
    let _two = FakeBridge::start(
        &t,
        "x",
        vec![recording("y-z", 1, "cycle", true, Some(7))],
        true,
    );
    assert!(runs_reach(&t, 2).await);
    let runs = get(&t, "/api/runs").await.json();
    let mut samples: Vec<i64> = Vec::new();
    for r in runs.as_array().unwrap() {
        let js = get(&t, &format!("/api/runs/{}/trace?format=json", r["id"]))
            .await
            .json();
        assert_eq!(
            js.as_array().unwrap().len() as i64,
            r["samples"].as_i64().unwrap(),
            "{r}"
        );
        samples.push(r["samples"].as_i64().unwrap());
    }
    samples.sort();
    assert_eq!(samples, [2499, 2500], "each run reads back its own samples");
    let files = std::fs::read_dir(&t.state.runs_dir).unwrap().count();
    assert_eq!(files, 2);
}

#[tokio::test(flavor = "multi_thread")]
async fn files_without_rows_are_reconciled_at_start() {
    let t = setup().await;
    let rec: contract::Recording =
        serde_json::from_value(recording("b5", 4, "cycle", true, None)).unwrap();
    let dir = &t.state.runs_dir;
    // A crash between the file and its row; a corrupt file; later, a duplicate.
    let name = server::record::write_mcap_unique(dir, "orphan.mcap", "lwr", &rec, None).unwrap();
    std::fs::write(dir.join("broken.mcap"), b"not an mcap").unwrap();
    let found = server::ingest::reconcile(&t.state).unwrap();
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(
        matches!(&found[0], server::ingest::Reconciled::SetAside { file, .. } if file == "broken.mcap")
    );
    let server::ingest::Reconciled::Stored { run_id, .. } = &found[1] else {
        panic!("{found:?}")
    };
    let run = get(&t, &format!("/api/runs/{run_id}")).await.json();
    assert_eq!(
        (
            run["robot"].as_str(),
            run["bridge"].as_str(),
            run["cycle"].as_u64()
        ),
        (Some("lwr"), Some("b5"), Some(4))
    );
    assert_eq!(run["samples"], 2500, "every sample back from the file");
    assert!(dir.join("broken.orphan").exists(), "set aside, not deleted");
    assert!(
        server::ingest::reconcile(&t.state).unwrap().is_empty(),
        "once"
    );
    std::fs::copy(dir.join(&name), dir.join("copy.mcap")).unwrap();
    let again = server::ingest::reconcile(&t.state).unwrap();
    assert_eq!(
        again,
        [server::ingest::Reconciled::Duplicate {
            file: "copy.mcap".into()
        }]
    );
    assert!(!dir.join("copy.mcap").exists());
    assert_eq!(
        get(&t, "/api/runs").await.json().as_array().unwrap().len(),
        1,
        "stored once"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_second_server_on_the_same_data_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = || {
        let mut c = ServerConfig::default();
        c.storage.data_dir = dir.path().to_path_buf();
        c.http.listen = "127.0.0.1:0".parse().unwrap();
        c.http.token = Some(TOKEN.into());
        c.zenoh.mode = server::config::ZenohMode::Peer;
        c.zenoh.listen = vec![];
        c
    };
    let first = server::Server::start(config()).await.unwrap();
    let e = server::Server::start(config())
        .await
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("in use by another server") && e.contains(&std::process::id().to_string()),
        "{e}"
    );
    first.stop().await.unwrap();
    let again = server::Server::start(config())
        .await
        .expect("free once the first stopped");
    again.stop().await.unwrap();
}
