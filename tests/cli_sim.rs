//! `phri sim` as a user runs it: the real binary writes the trace, summary and figures.

use std::process::Command;

fn phri(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phri"))
        .args(args)
        .output()
        .expect("run phri")
}

const COLUMNS: &str = "t,x,tau,xi,k,beta,tank,p_x,p_y,p_z,pd_x,pd_y,pd_z,vd_x,vd_y,vd_z,v_x,v_y,v_z,f_x,f_y,f_z,fh_x,fh_y,fh_z,uc_norm,q_w,q_x,q_y,q_z,qd_w,qd_x,qd_y,qd_z,err_r,k_r,mh_x,mh_y,mh_z,cycle";

#[test]
fn every_scenario_writes_its_trace_summary_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    for scenario in [
        "autonomous",
        "repair",
        "faster-user",
        "slower-user",
        "teach",
        "retrain",
        "reorient",
    ] {
        let out_dir = dir.path().join(scenario);
        let out = phri(&[
            "sim",
            "--scenario",
            scenario,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{scenario}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let trace = std::fs::read_to_string(out_dir.join("trace.csv")).unwrap();
        let mut lines = trace.lines();
        let header = lines.next().unwrap();
        assert_eq!(header, COLUMNS);
        let rows: Vec<&str> = lines.collect();
        assert!(rows.len() > 10_000, "{scenario}: {} rows", rows.len());
        assert!(rows.iter().all(|r| r.split(',').count() == 40));
        // The orientation's columns: unit quaternions, and on the LWR4+ the controller's
        // rotational stiffness (it commands the orientation) with the error it yields to.
        let column = |name: &str| COLUMNS.split(',').position(|c| c == name).unwrap();
        let (q_w, qd_w, k_r) = (column("q_w"), column("qd_w"), column("k_r"));
        let mut k_r_max: f64 = 0.0;
        for r in &rows {
            let v: Vec<f64> = r.split(',').map(|c| c.parse().unwrap()).collect();
            for at in [q_w, qd_w] {
                let n = v[at..at + 4].iter().map(|c| c * c).sum::<f64>().sqrt();
                assert!((n - 1.0).abs() < 1e-6, "{scenario}: |q| = {n} in {r}");
            }
            k_r_max = k_r_max.max(v[k_r]);
        }
        let r = control::ControllerParams::default().rotation;
        assert!(
            k_r_max > r.k_init && k_r_max <= r.k_max,
            "{scenario}: k_r at most {k_r_max}"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["scenario"], scenario);
        assert_eq!(
            summary["config"]["controller"]["stiffness"]["k_max"],
            2000.0
        );
        assert!(summary["figures"].as_object().unwrap().len() >= 4);
        let figures: Vec<_> = std::fs::read_dir(&out_dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.path().extension().is_some_and(|x| x == "png"))
            .collect();
        assert!(figures.len() >= 5, "{scenario}: {} figures", figures.len());
        for f in figures {
            let bytes = std::fs::read(f.path()).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        }
        // On the LWR4+ the controller commands the orientation: every cycle has its plot.
        let cycles = usize::from(!summary["figures"]["cycle2_finished"].is_null()) + 1;
        let oriented = std::fs::read_dir(&out_dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with("orientation.png"))
            .count();
        assert_eq!(
            oriented, cycles,
            "{scenario}: {oriented} orientation figures"
        );
    }
}

#[test]
fn bad_arguments_exit_2_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("x");
    let out = phri(&[
        "sim",
        "--scenario",
        "dance",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scenario `dance`"));
    let out = phri(&[
        "sim",
        "--scenario",
        "repair",
        "--friction",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--friction = 2 is outside"));
    let out = phri(&[
        "sim",
        "--scenario",
        "reorient",
        "--plant",
        "point-mass",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--scenario reorient needs --plant lwr4"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!out_dir.exists(), "nothing may be written");
}
