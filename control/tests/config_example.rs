//! config/controller.toml is loaded here, so the documented example cannot rot.

use control::{ControllerParams, TankSwitching, TimingLaw};

const EXAMPLE: &str = include_str!("../../config/controller.toml");

#[test]
fn the_example_is_valid_and_is_table_i() {
    let params: ControllerParams = toml::from_str(EXAMPLE).expect("config/controller.toml parses");
    params.validate().expect("config/controller.toml is valid");
    assert_eq!(params, ControllerParams::default());
}

#[test]
fn every_key_is_optional_and_unknown_keys_are_rejected() {
    let params: ControllerParams = toml::from_str("[stiffness]\nk_max = 1500.0\n").unwrap();
    assert_eq!(params.stiffness.k_max, 1500.0);
    assert_eq!(params.timing.a_tau, 800.0);
    let err = toml::from_str::<ControllerParams>("[stiffness]\nk_maxx = 1.0\n").unwrap_err();
    assert!(err.to_string().contains("k_maxx"), "{err}");
}

#[test]
fn variants_and_range_errors_name_the_key() {
    let params: ControllerParams = toml::from_str(
        "[timing]\nlaw = \"phase_stopping\"\n[tank]\nswitching = { kind = \"smooth\" }\n",
    )
    .unwrap();
    assert_eq!(params.timing.law, TimingLaw::PhaseStopping);
    assert!(
        matches!(params.tank.switching, TankSwitching::Smooth { band_low, .. } if band_low == 0.01)
    );
    let params: ControllerParams = toml::from_str("[stiffness]\nk_max = -1.0\n").unwrap();
    assert_eq!(
        params.validate().unwrap_err().to_string(),
        "stiffness.k_max = -1 is outside the allowed range (0, 100000]"
    );
}
