//! `POST /api/models` end to end through the router: a 13.7 s demonstration at 1 kHz
//! (13,701 samples) read from SQLite, trained with N = 110, evaluated, stored.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use axum::body::Body;
use axum::extract::connect_info::MockConnectInfo;
use axum::http::{Request, StatusCode, header};
use criterion::{Criterion, criterion_group, criterion_main};
use server::config::ServerConfig;
use server::robots::Robots;
use server::{AppState, Inner, app};
use tower::ServiceExt;

fn post_models(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let state = rt.block_on(async {
        let mut config = ServerConfig::default();
        config.storage.data_dir = dir.path().to_path_buf();
        config.zenoh.mode = server::config::ZenohMode::Peer;
        config.zenoh.listen = vec![];
        let session = zenoh::open(config.zenoh_config().unwrap()).await.unwrap();
        let (tx, _rx) = tokio::sync::mpsc::channel(server::ingest::QUEUE);
        let robots = Robots::start(session, Duration::from_secs(1), tx.clone())
            .await
            .unwrap();
        AppState::new(Inner {
            db: server::db::Db::open(&dir.path().join("phri.sqlite3")).unwrap(),
            robots,
            config,
            token: "bench-token-0123456789".into(),
            runs_dir: dir.path().to_path_buf(),
            auto_retrain: AtomicBool::new(false),
            ingest: tx,
            tickets: Default::default(),
            stream_clients: Default::default(),
            trainings: Default::default(),
            sessions: Default::default(),
            demonstrated: Default::default(),
        })
    });
    let router = app(state).layer(MockConnectInfo(SocketAddr::from(([127, 0, 0, 1], 1))));
    let csv = sim::scenario::reference_demonstration(13.7).to_csv();
    let request = |method: &str, uri: &str, ct: &str, body: String| {
        Request::builder()
            .method(method)
            .uri(uri)
            .header(header::CONTENT_TYPE, ct)
            .header(header::AUTHORIZATION, "Bearer bench-token-0123456789")
            .body(Body::from(body))
            .unwrap()
    };
    let r = rt
        .block_on(
            router
                .clone()
                .oneshot(request("POST", "/api/demonstrations", "text/csv", csv)),
        )
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    c.bench_function("post_models_13_7s_n110", |b| {
        b.iter(|| {
            let r = rt
                .block_on(router.clone().oneshot(request(
                    "POST",
                    "/api/models",
                    "application/json",
                    "{\"demonstration_id\": 1}".into(),
                )))
                .unwrap();
            assert_eq!(r.status(), StatusCode::CREATED);
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = post_models
}
criterion_main!(benches);
