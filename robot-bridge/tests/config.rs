//! config/bridge.toml loads; bad files give one message naming the key.

use bridge::config::{Backend, BridgeConfig};

#[test]
fn the_example_file_loads_with_the_documented_defaults() {
    let c = BridgeConfig::from_toml(include_str!("../../config/bridge.toml")).unwrap();
    assert_eq!(c.robot, "lwr");
    assert_eq!(c.backend, Backend::Sim);
    assert_eq!(c.fri.listen.port(), 49938);
    assert_eq!(c.controller, control::ControllerParams::default());
    assert_eq!(c.limits, bridge::Limits::default());
    assert_eq!(c.realtime.priority, Some(80));
    assert_eq!(c.zenoh.connect, vec!["tcp/127.0.0.1:7447".to_string()]);
    // An empty file is the same configuration.
    assert_eq!(BridgeConfig::from_toml("").unwrap(), c);
}

#[test]
fn errors_name_the_key() {
    for (text, expected) in [
        ("backend = \"usb\"", "backend"),
        ("robot = \"a/b\"", "robot = a/b is invalid"),
        ("[fri]\nmode = \"joint\"", "fri.mode = joint is invalid"),
        (
            "[fri]\nlisten = \"nowhere\"",
            "fri.listen = nowhere is invalid",
        ),
        ("[sim]\nfriction = 2.0", "sim.friction = 2 is invalid"),
        (
            "[realtime]\npriority = 120",
            "realtime.priority = 120 is invalid",
        ),
        (
            "[controller.stiffness]\nk_max = -5.0",
            "controller.stiffness.k_max = -5",
        ),
        (
            "[limits]\nmax_speed = 0.0",
            "limits.max_speed = 0 is invalid",
        ),
        (
            "[limits]\nworkspace_min = [0.0, 0.0, 2.0]",
            "limits.workspace_min[2]",
        ),
        (
            "[zenoh]\nmode = \"router\"",
            "zenoh.mode = router is invalid",
        ),
        ("[sim]\nfrictoin = 0.1", "frictoin"),
        ("[fri]\nrot_stiffness = \"high\"", "rot_stiffness"),
    ] {
        let err = BridgeConfig::from_toml(text).unwrap_err().to_string();
        assert!(
            err.contains(expected),
            "{text:?}: {err:?} lacks {expected:?}"
        );
        assert_eq!(err.lines().count(), 1, "one line: {err}");
    }
}

#[test]
fn the_compose_configuration_loads() {
    let c = BridgeConfig::from_toml(include_str!("../../config/compose/bridge.toml")).unwrap();
    assert_eq!(c.backend, Backend::Fri);
    assert_eq!(c.fri.listen.port(), 49938);
    assert_eq!(c.zenoh.connect, vec!["tcp/127.0.0.1:7447".to_string()]);
}
