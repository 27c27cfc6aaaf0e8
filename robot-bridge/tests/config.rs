//! config/bridge.toml loads; bad files give one message naming the key.

use bridge::config::{Backend, BridgeConfig};

#[test]
fn the_example_file_loads_with_the_documented_defaults() {
    let c = BridgeConfig::from_toml(include_str!("../../config/bridge.toml")).unwrap();
    assert_eq!(c.robot, "lwr");
    assert_eq!(c.backend, Backend::Sim);
    assert_eq!(c.fri.bind, "192.168.0.100:49938".parse().unwrap());
    assert_eq!(c.fri.krc_address, Some("192.168.0.10".parse().unwrap()));
    assert_eq!(*c.controller, control::ControllerParams::default());
    assert_eq!(c.limits, bridge::Limits::default());
    assert_eq!(c.teleop, control::TeleopParams::default());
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
        ("[fri]\nbind = \"nowhere\"", "fri.bind = nowhere is invalid"),
        (
            "[fri]\nkrc_address = \"krc\"",
            "fri.krc_address = krc is invalid",
        ),
        (
            "[sim]\ninject_fault = \"sometimes\"",
            "sim.inject_fault = sometimes is invalid",
        ),
        (
            "[teleop]\nmax_force = 500.0",
            "teleop.max_force = 500 is outside the allowed range (0, 140]",
        ),
        (
            "[limits]\nmax_external_force = 30.0",
            "teleop.max_force = 40 is invalid: at most limits.max_external_force = 30 N",
        ),
        ("[teleop]\ndeadman_ms = 100", "unknown field `deadman_ms`"),
        (
            "[limits]\nmax_command_force = 500.0",
            "limits.max_command_force = 500 is outside the allowed range (0, 280]",
        ),
        (
            "[limits]\nmax_reference_speed = 1.0",
            "limits.max_reference_speed = 1 is outside the allowed range (0, 0.25]",
        ),
        (
            "[limits]\njoint_torque = [300.0, 176.0, 100.0, 100.0, 100.0, 30.0, 30.0]",
            "limits.joint_torque[0] = 300 is outside the allowed range (0, 176]",
        ),
        (
            "[controller.impedance]\nk_c = 100000.0",
            "controller.impedance.k_c = 100000 is outside the allowed range (0, 3000]",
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
            "limits.max_speed = 0 is outside the allowed range (0, 1.37]",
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
fn errors_are_typed_by_what_is_wrong() {
    use bridge::config::ConfigError;
    let err = |text: &str| BridgeConfig::from_toml(text).unwrap_err();
    assert!(matches!(err("backend = 3"), ConfigError::Syntax(_)));
    assert!(matches!(err("[fri]\nmode = \"joint\""),
            ConfigError::Invalid { key, value, .. } if key == "fri.mode" && value == "joint"));
    assert!(matches!(
        err("[controller.impedance]\nk_c = 100000.0"),
        ConfigError::Controller(e) if e.to_string().starts_with("impedance.k_c = 100000")
    ));
    assert!(matches!(
        err("[limits]\nmax_speed = 0.0"),
        ConfigError::Limits(_)
    ));
    assert!(matches!(
        err("[teleop]\nmax_force = 500.0"),
        ConfigError::Teleop(_)
    ));
}

#[test]
fn the_compose_configuration_loads() {
    let c = BridgeConfig::from_toml(include_str!("../../config/compose/bridge.toml")).unwrap();
    assert_eq!(c.backend, Backend::Fri);
    assert_eq!(c.fri.bind.port(), 49938);
    // The old key still reads.
    let old = BridgeConfig::from_toml("[fri]\nlisten = \"127.0.0.1:49938\"\n").unwrap();
    assert_eq!(old.fri.bind, "127.0.0.1:49938".parse().unwrap());
    assert_eq!(
        c.zenoh.config_file.as_deref(),
        Some(std::path::Path::new("zenoh/bridge-lwr.json5")),
        "the generated profile's identity of robot lwr"
    );
}
