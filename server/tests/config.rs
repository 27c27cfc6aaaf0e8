//! config/server.toml loads and equals the defaults; bad files name the key.

use server::ServerConfig;

#[test]
fn the_example_file_is_the_defaults() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/server.toml"
    ))
    .unwrap();
    assert_eq!(
        ServerConfig::from_toml(&text).unwrap(),
        ServerConfig::default()
    );
}

#[test]
fn errors_name_the_key() {
    for (text, key) in [
        ("[http]\nstream_hz = 0\n", "http.stream_hz"),
        ("[http]\nlisten = \"nowhere\"\n", "listen"),
        ("[http]\ntoken = \"short\"\n", "http.token"),
        ("[zenoh]\nmode = \"hub\"\n", "zenoh.mode"),
        ("[robots]\ntimeout_ms = 5\n", "robots.timeout_ms"),
        ("[workspace]\nmin = [0, 0, 2]\n", "workspace.min[2]"),
        ("[http]\ncolour = 1\n", "colour"),
        (
            "[foxglove]\nlisten = \"0.0.0.0:8765\"\n",
            "foxglove.public = true",
        ),
        (
            "[foxglove]\nlisten = \"0.0.0.0:8765\"\npublic = true\n",
            "foxglove.tls_certificate",
        ),
        (
            "[foxglove]\ntls_certificate = \"c.pem\"\n",
            "foxglove.tls_private_key go together",
        ),
        (
            "[foxglove]\nallowed_origins = [\"https://app.foxglove.dev/\"]\n",
            "foxglove.allowed_origins",
        ),
    ] {
        let e = ServerConfig::from_toml(text).unwrap_err();
        assert!(e.to_string().contains(key), "{text:?}: {e}");
    }
}

#[test]
fn the_compose_configuration_loads() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/compose/server.toml"
    ))
    .unwrap();
    let c = ServerConfig::from_toml(&text).unwrap();
    assert_eq!(
        c.zenoh.config_file.as_deref(),
        Some(std::path::Path::new("zenoh/server.json5")),
        "the generated profile's server identity"
    );
    assert!(!c.http.open_reads_on_loopback);
}
