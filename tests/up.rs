//! `phri up` refuses a taken port with one line, before it starts or announces anything.

use std::net::TcpListener;
use std::process::Command;

#[test]
fn a_taken_port_is_one_line_before_anything_is_up() {
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let http = taken.local_addr().unwrap();
    let free = TcpListener::bind("127.0.0.1:0").unwrap();
    let zenoh = format!("tcp/{}", free.local_addr().unwrap());
    drop(free);
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    for (flag, args) in [
        (
            "--http",
            vec![
                "--http".to_string(),
                http.to_string(),
                "--zenoh".into(),
                zenoh.clone(),
            ],
        ),
        (
            "--zenoh",
            vec![
                "--http".to_string(),
                "127.0.0.1:0".into(),
                "--zenoh".into(),
                format!("tcp/{http}"),
            ],
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_phri"))
            .arg("up")
            .args(&args)
            .arg("--data-dir")
            .arg(&data)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(flag) && stderr.contains("cannot listen"),
            "{stderr}"
        );
        assert!(!stderr.contains("phri is up"), "{stderr}");
        assert!(!data.exists(), "nothing was created");
    }
}
