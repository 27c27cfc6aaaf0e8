//! `phri dmp train` / `phri dmp rollout` as a user runs them: the real binary, real files.

use std::path::Path;
use std::process::Command;

fn phri(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phri"))
        .args(args)
        .output()
        .expect("run phri")
}

/// Trains `demo` into `model` and rolls it out into `rollout`, both of which must succeed;
/// returns what `phri dmp train` printed.
fn train_and_roll_out(demo: &Path, model: &Path, rollout: &Path) -> String {
    let run_ok = |args: &[&str]| {
        let out = phri(args);
        assert!(
            out.status.success(),
            "phri {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let (demo, model, rollout) = (
        demo.to_str().unwrap(),
        model.to_str().unwrap(),
        rollout.to_str().unwrap(),
    );
    let trained = run_ok(&["dmp", "train", demo, "--out", model]);
    run_ok(&["dmp", "rollout", model, "--out", rollout]);
    trained
}

fn demo_csv(rows: usize) -> String {
    let mut s = String::from("t,x,y,z\n");
    for i in 0..rows {
        let t = i as f64 * 0.01;
        let u = t / ((rows - 1) as f64 * 0.01);
        let m = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let bump = 64.0 * (u * (1.0 - u)).powi(3);
        s.push_str(&format!(
            "{t},{},{},{}\n",
            0.4 + 0.2 * m,
            -0.1 + 0.1 * m,
            0.3 + 0.05 * bump
        ));
    }
    s
}

#[test]
fn train_then_rollout_reproduces_the_demonstration() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo.csv");
    std::fs::write(&demo, demo_csv(301)).unwrap();
    let (model, rollout) = (
        dir.path().join("model.json"),
        dir.path().join("rollout.csv"),
    );
    let stdout = train_and_roll_out(&demo, &model, &rollout);
    assert!(
        stdout.contains("trained 110 kernels on 301 samples"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&rollout).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(text.lines().next(), Some("t,x,y,z"));
    assert_eq!(rows.len(), 3001);
    let last = rows.last().unwrap();
    assert!((last[0] - 3.0).abs() < 1e-9);
    assert!(
        (last[1] - 0.6).abs() < 1e-3 && (last[3] - 0.3).abs() < 1e-3,
        "{last:?}"
    );
    let mid = &rows[1500];
    assert!(
        (mid[3] - 0.35).abs() < 1e-3,
        "the lift on z is reproduced: {mid:?}"
    );
}

fn assert_input_error(dir: &Path, csv: &str, expected: &str) {
    let demo = dir.join("bad.csv");
    std::fs::write(&demo, csv).unwrap();
    let model = dir.join("never.json");
    let out = phri(&[
        "dmp",
        "train",
        demo.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains(expected),
        "{stderr:?} should contain {expected:?}"
    );
    assert!(!model.exists(), "nothing may be written");
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn bad_demonstrations_give_one_line_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = demo_csv(100);
    let line = |n: usize| good.lines().nth(n - 1).unwrap().to_string();
    let replace_line =
        |n: usize, with: &str| good.replacen(&format!("{}\n", line(n)), &format!("{with}\n"), 1);
    assert_input_error(
        dir.path(),
        &good.replacen("t,x,y,z", "t,x,y", 1),
        "no column `z`",
    );
    assert_input_error(
        dir.path(),
        &good.replacen("t,x,y,z", "t,x,y,z,w", 1),
        "unexpected column `w`",
    );
    assert_input_error(
        dir.path(),
        &replace_line(5, "0.03,abc,0,0"),
        "line 5, column x: `abc` is not a number",
    );
    assert_input_error(
        dir.path(),
        &replace_line(7, "0.05,0.4,NaN,0.3"),
        "line 7, column y: value is NaN",
    );
    assert_input_error(
        dir.path(),
        &replace_line(7, "0.05,0.4,0.1,inf"),
        "line 7, column z: value is NaN or infinite",
    );
    assert_input_error(
        dir.path(),
        &replace_line(9, "0.01,0.4,0.1,0.3"),
        "line 9: time 0.01 s is not after",
    );
    assert_input_error(dir.path(), &replace_line(9, &line(8)), "line 9: time");
    assert_input_error(dir.path(), &demo_csv(10), "10 samples, at least 30 needed");
    let flat: String = std::iter::once("t,x,y,z\n".to_string())
        .chain((0..40).map(|_| "2,0,0,0\n".to_string()))
        .collect();
    assert_input_error(dir.path(), &flat, "zero duration");
    assert_input_error(dir.path(), "", "empty");
}

#[test]
fn bad_arguments_and_models_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo.csv");
    std::fs::write(&demo, demo_csv(100)).unwrap();
    let model = dir.path().join("m.json");
    let out = phri(&[
        "dmp",
        "train",
        demo.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--kernels",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("--kernels = 1 is outside the allowed range [2, 5000]")
    );
    assert!(!model.exists());

    std::fs::write(&model, "{\"schema_version\": 1}").unwrap();
    let rollout = dir.path().join("r.csv");
    let out = phri(&[
        "dmp",
        "rollout",
        model.to_str().unwrap(),
        "--out",
        rollout.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing field"));
    assert!(!rollout.exists());

    let out = phri(&[
        "dmp",
        "rollout",
        "/nonexistent/m.json",
        "--out",
        rollout.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
}

/// `demo_csv` with an orientation: 45 degrees about z by the same minimum-jerk profile,
/// from a start tilted 90 degrees about x, written with the quaternion's sign flipped on
/// every tenth line (the same rotation).
fn pose_csv(rows: usize) -> String {
    let mut s = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for (i, line) in demo_csv(rows).lines().skip(1).enumerate() {
        let u = i as f64 / (rows - 1) as f64;
        let m = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let half = 0.5 * 45f64.to_radians() * m;
        let (c, s0) = (half.cos(), half.sin());
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // (cos a + k sin a) * (h + i h): about z, after 90 degrees about x.
        let q = [c * h, c * h, s0 * h, s0 * h];
        let sign = if i % 10 == 9 { -1.0 } else { 1.0 };
        s.push_str(&format!(
            "{line},{},{},{},{}\n",
            q[0] * sign,
            q[1] * sign,
            q[2] * sign,
            q[3] * sign
        ));
    }
    s
}

#[test]
fn a_demonstration_with_orientation_trains_and_rolls_out_its_quaternions() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("pose.csv");
    std::fs::write(&demo, pose_csv(301)).unwrap();
    let (model, rollout) = (
        dir.path().join("model.json"),
        dir.path().join("rollout.csv"),
    );
    let stdout = train_and_roll_out(&demo, &model, &rollout);
    assert!(
        stdout.contains(" deg -> "),
        "the orientation error is reported: {stdout}"
    );
    let json = std::fs::read_to_string(&model).unwrap();
    assert!(json.contains("\"schema_version\": 2") && json.contains("\"orientation\""));
    let text = std::fs::read_to_string(&rollout).unwrap();
    assert_eq!(text.lines().next(), Some("t,x,y,z,qw,qx,qy,qz"));
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3001);
    // The angle between two unit quaternions, from their dot product.
    let angle = |a: &[f64], b: [f64; 4]| {
        let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        2.0 * dot.abs().min(1.0).acos()
    };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let at = |deg: f64| {
        let half = 0.5 * deg.to_radians();
        [
            half.cos() * h,
            half.cos() * h,
            half.sin() * h,
            half.sin() * h,
        ]
    };
    for (row, deg) in [(0, 0.0), (1500, 22.5), (3000, 45.0)] {
        let q = &rows[row][4..8];
        let norm: f64 = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "row {row}: norm {norm}");
        let off = angle(q, at(deg)).to_degrees();
        assert!(
            off < 0.05,
            "row {row}: {off} deg from the demonstration's {deg} deg"
        );
    }
}

#[test]
fn bad_quaternions_give_exit_2_with_line_and_column_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = pose_csv(100);
    let line = |n: usize| good.lines().nth(n - 1).unwrap().to_string();
    let with_q = |n: usize, q: &str| {
        let old = line(n);
        let position: Vec<&str> = old.split(',').take(4).collect();
        good.replacen(
            &format!("{old}\n"),
            &format!("{},{q}\n", position.join(",")),
            1,
        )
    };
    assert_input_error(
        dir.path(),
        &with_q(6, "0,0,0,0"),
        "line 6, columns qw,qx,qy,qz: the quaternion's norm is 0, expected 1",
    );
    assert_input_error(
        dir.path(),
        &with_q(8, "1,NaN,0,0"),
        "line 8, column qx: value is NaN",
    );
    assert_input_error(
        dir.path(),
        &with_q(8, "0.5,0.5,0.5,0"),
        "line 8, columns qw,qx,qy,qz: the quaternion's norm is 0.866",
    );
    assert_input_error(
        dir.path(),
        &good.replacen("t,x,y,z,qw,qx,qy,qz", "t,x,y,z,qw,qx,qy", 1),
        "no column `qz`",
    );
}
