//! The LWR4+'s safe envelope of the gains (specs/lwr4.md 3.2-3.3): k_c + k_max at most
//! 5000 N/m, and a damping ratio between 0.05 and 1 at that stiffness on the heaviest
//! direction.

use control::ControllerParams;

fn with(f: impl Fn(&mut ControllerParams)) -> ControllerParams {
    let mut p = ControllerParams::default();
    f(&mut p);
    p
}

#[test]
fn table_one_is_inside_the_envelope() {
    ControllerParams::default().validate().unwrap();
}

#[test]
fn the_issues_mid_cycle_gains_are_refused_with_the_field() {
    // PUT /api/robots/lwr/gains {"impedance":{"k_c":100000,"d_d":[10000,10000,10000]}}
    let p = with(|p| {
        p.impedance.k_c = 1e5;
        p.impedance.d_d = [1e4; 3];
    });
    let e = p.validate().unwrap_err();
    assert_eq!(e.field, "impedance.k_c");
    assert!(e.to_string().contains("(0, 3000]"), "{e}");
    assert!(e.to_string().contains("5000 N/m"), "{e}");
    let e = with(|p| p.impedance.d_d = [25.0, 1e4, 25.0])
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "impedance.d_d[1]");
}

#[test]
fn the_stiffness_bound_is_k_c_plus_k_max() {
    assert!(with(|p| p.impedance.k_c = 3000.0).validate().is_ok());
    assert_eq!(
        with(|p| p.impedance.k_c = 3000.5)
            .validate()
            .unwrap_err()
            .field,
        "impedance.k_c"
    );
    let e = with(|p| {
        p.stiffness.k_max = 5000.0;
        p.stiffness.k_init = 1000.0;
    })
    .validate()
    .unwrap_err();
    assert_eq!(e.field, "stiffness.k_max");
}

#[test]
fn the_damping_bound_is_a_damping_ratio_of_one() {
    // zeta = D / (2 sqrt(K m)) with K = 2010 N/m (TABLE I) and m = 7.4 kg: D = 243.9 N s/m.
    let d_max = 2.0 * (2010.0f64 * 7.4).sqrt();
    assert!((d_max - 243.9).abs() < 0.05);
    assert!(
        with(|p| p.impedance.d_d = [d_max - 0.1; 3])
            .validate()
            .is_ok()
    );
    let e = with(|p| p.impedance.d_d = [d_max + 0.1; 3])
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "impedance.d_d[0]");
    assert!(e.to_string().contains("[12.2, 244]"), "{e}");
    // A softer arm allows less damping.
    let e = with(|p| {
        p.stiffness.k_max = 200.0;
        p.stiffness.k_init = 100.0;
        p.impedance.d_d = [100.0; 3];
    })
    .validate()
    .unwrap_err();
    assert_eq!(e.field, "impedance.d_d[0]");
}

#[test]
fn the_damping_has_a_floor_of_a_damping_ratio_of_a_twentieth() {
    // The issue's next-cycle gains: d_d = 0.001 N s/m with k_c = 3000 (5000 N/m in all).
    let e = with(|p| {
        p.impedance.k_c = 3000.0;
        p.impedance.d_d = [0.001; 3];
    })
    .validate()
    .unwrap_err();
    assert_eq!(e.field, "impedance.d_d[0]");
    // zeta = D / (2 sqrt(K m)) = 0.05 with K = 5000 N/m and m = 7.4 kg: D = 19.2 N s/m.
    assert!(e.to_string().contains("[19.2, 385]"), "{e}");
    assert!(e.to_string().contains("at least 0.05"), "{e}");
    // With TABLE I's 2010 N/m the floor is 12.2 N s/m, half TABLE I's 25.
    let d_min = 0.1 * (2010.0f64 * 7.4).sqrt();
    assert!((d_min - 12.20).abs() < 0.01);
    assert!((control::min_damping(2010.0) - d_min).abs() < 1e-12);
    assert!(
        with(|p| p.impedance.d_d = [d_min + 0.01; 3])
            .validate()
            .is_ok()
    );
    let e = with(|p| p.impedance.d_d = [25.0, 25.0, d_min - 0.01])
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "impedance.d_d[2]");
}
