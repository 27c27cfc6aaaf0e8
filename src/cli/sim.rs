//! `phri sim`: run a scenario of the paper in the simulator and write its trace, summary
//! and figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;
use control::TimingLaw;
use sim::PlantKind;
use sim::scenario::{Cycle, ScenarioConfig, ScenarioName, ScenarioOutput, TRACE_COLUMNS};

use super::{CliError, write_atomically};
use crate::plot::{COLORS, Panel, Series, paths, stacked};

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub(super) struct SimArgs {
    #[command(subcommand)]
    study: Option<super::sim_study::Study>,
    /// The scenario: autonomous, repair, faster-user, slower-user, teach, retrain or reorient.
    #[arg(long, value_parser = parse_scenario, required = true)]
    scenario: Option<ScenarioName>,
    /// Output directory (created if missing).
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Robot model: lwr4 (7 joints, KUKA layer) or point-mass (eq. 7).
    #[arg(long, default_value = "lwr4", value_parser = parse_plant)]
    plant: PlantKind,
    /// Residual joint friction as a fraction of the identified values (lwr4 only).
    #[arg(long, default_value_t = sim::ArmParams::default().friction_fraction)]
    friction: f64,
    /// Feed the desired motion forward through the Cartesian model, eq. (10).
    #[arg(long)]
    feedforward: bool,
    /// Timing law: robust (the default), synchronized (the paper's, literally),
    /// phase_stopping or fixed.
    #[arg(long, default_value = "robust", value_parser = parse_law)]
    law: TimingLaw,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip the PNG figures.
    #[arg(long)]
    no_figures: bool,
}

fn parse_scenario(s: &str) -> Result<ScenarioName, sim::scenario::UnknownScenario> {
    s.parse()
}

pub(crate) fn parse_law(s: &str) -> Result<TimingLaw, String> {
    TimingLaw::ALL
        .into_iter()
        .find(|l| l.as_str() == s)
        .ok_or_else(|| {
            let names: Vec<&str> = TimingLaw::ALL.iter().map(|l| l.as_str()).collect();
            format!("unknown timing law `{s}` (one of {})", names.join(", "))
        })
}

fn parse_plant(s: &str) -> Result<PlantKind, String> {
    match s {
        "lwr4" => Ok(PlantKind::Lwr4),
        "point-mass" => Ok(PlantKind::PointMass),
        _ => Err(format!("unknown plant `{s}` (lwr4 or point-mass)")),
    }
}

pub(super) fn run_cli(args: SimArgs) -> Result<(), CliError> {
    if let Some(study) = args.study {
        return super::sim_study::run_cli(study);
    }
    let (Some(scenario), Some(out)) = (args.scenario, args.out.clone()) else {
        return Err(CliError::Input(
            "phri sim needs --scenario and --out (or a study: report, sweep)".into(),
        ));
    };
    if scenario == ScenarioName::Reorient && args.plant == PlantKind::PointMass {
        return Err(CliError::Input(
            "--scenario reorient needs --plant lwr4: the point mass has no orientation to twist"
                .into(),
        ));
    }
    if !(0.0..=1.0).contains(&args.friction) {
        return Err(CliError::Input(format!(
            "--friction = {} is outside the allowed range [0, 1]",
            args.friction
        )));
    }
    let mut config = ScenarioConfig {
        plant: args.plant,
        ..ScenarioConfig::default()
    };
    config.arm.friction_fraction = args.friction;
    config.arm.seed = args.seed;
    config.controller.impedance.feedforward = args.feedforward;
    config.controller.timing.law = args.law;
    let output = sim::scenario::run(scenario, &config);

    std::fs::create_dir_all(&out).map_err(|e| {
        CliError::Input(format!(
            "{}: cannot create the directory: {e}",
            out.display()
        ))
    })?;
    write_atomically(&out.join("trace.csv"), trace_csv(&output.cycles).as_bytes())?;
    let summary = serde_json::to_string_pretty(&output.summary)
        .map_err(|e| CliError::Other(anyhow::anyhow!("summary: {e}")))?;
    write_atomically(&out.join("summary.json"), summary.as_bytes())?;
    if !args.no_figures {
        figures(&out, &output, &config).map_err(CliError::Other)?;
    }
    println!(
        "{} ({} cycle(s)) -> {}",
        scenario,
        output.cycles.len(),
        out.display()
    );
    let figures = serde_json::to_value(output.summary.figures)
        .map_err(|e| CliError::Other(anyhow::anyhow!("figures: {e}")))?;
    for (name, value) in figures.as_object().into_iter().flatten() {
        match value.as_f64() {
            Some(v) => println!("  {name}: {v:.4}"),
            None => println!("  {name}: {value}"),
        }
    }
    Ok(())
}

/// The trace: the columns of [`TRACE_COLUMNS`] and the cycle number, one row per period.
pub(super) fn trace_csv(cycles: &[Cycle]) -> String {
    let mut out = String::with_capacity(cycles.iter().map(|c| c.rows.len()).sum::<usize>() * 450);
    out.push_str(&TRACE_COLUMNS.join(","));
    out.push_str(",cycle\n");
    for (n, cycle) in cycles.iter().enumerate() {
        for row in &cycle.rows {
            for v in row.values() {
                // Writing into a String cannot fail.
                let _ = write!(out, "{v},");
            }
            let _ = writeln!(out, "{}", n + 1);
        }
    }
    out
}

fn every<T: Copy>(items: &[T], n: usize) -> Vec<T> {
    items.iter().step_by(n.max(1)).copied().collect()
}

fn figures(dir: &Path, output: &ScenarioOutput, config: &ScenarioConfig) -> anyhow::Result<()> {
    let k_max = config.controller.stiffness.k_max;
    let tau_s = config.tau_s;
    let many = output.cycles.len() > 1;
    for (n, cycle) in output.cycles.iter().enumerate() {
        let prefix = if many {
            format!("cycle{}_", n + 1)
        } else {
            String::new()
        };
        let rows = every(&cycle.rows, 10);
        let series = |label, color, f: &dyn Fn(&sim::scenario::TraceRow) -> f64| Series {
            label,
            points: rows.iter().map(|r| (r.t, f(r))).collect(),
            color,
        };
        let axes = ["x", "y", "z"];
        let mut tracking: Vec<Panel> = (0..3)
            .map(|a| Panel {
                y_label: axes[a],
                series: vec![
                    series("p (m)", COLORS[0], &|r| r.p[a]),
                    series("p_d (m)", COLORS[1], &|r| r.pd[a]),
                ],
                marks: vec![],
            })
            .collect();
        tracking.push(Panel {
            y_label: "|p - p_d| (mm)",
            series: vec![series("|e|", COLORS[2], &|r| (r.p - r.pd).norm() * 1e3)],
            marks: vec![],
        });
        stacked(
            &dir.join(format!("{prefix}tracking.png")),
            "Position and tracking error (Fig. 3, 5)",
            "t (s)",
            &tracking,
        )?;
        stacked(
            &dir.join(format!("{prefix}stiffness.png")),
            "Variable stiffness, force and error (Fig. 4, 6)",
            "t (s)",
            &[
                Panel {
                    y_label: "k (N/m)",
                    series: vec![series("k", COLORS[0], &|r| r.k)],
                    marks: vec![(k_max, "k_max")],
                },
                Panel {
                    y_label: "force (N)",
                    series: vec![
                        series("|F_h| true", COLORS[1], &|r| r.fh.norm()),
                        series("|f| conditioned", COLORS[2], &|r| r.f.norm()),
                    ],
                    marks: vec![],
                },
                Panel {
                    y_label: "|e| (mm)",
                    series: vec![series("|e|", COLORS[3], &|r| (r.p - r.pd).norm() * 1e3)],
                    marks: vec![],
                },
            ],
        )?;
        let clip = 4.0 * tau_s;
        stacked(
            &dir.join(format!("{prefix}timing.png")),
            "Phase and duration (Fig. 4, 8)",
            "t (s)",
            &[
                Panel {
                    y_label: "phase x",
                    series: vec![series("x", COLORS[0], &|r| r.x)],
                    marks: vec![],
                },
                Panel {
                    y_label: "tau (s, clipped at 4 tau_s)",
                    series: vec![series("tau", COLORS[1], &|r| r.tau.min(clip))],
                    marks: vec![(tau_s, "tau_s")],
                },
            ],
        )?;
        stacked(
            &dir.join(format!("{prefix}tank.png")),
            "Energy tank and control input (Fig. 7, 9)",
            "t (s)",
            &[
                Panel {
                    y_label: "p_t (J)",
                    series: vec![series("tank energy", COLORS[0], &|r| r.tank)],
                    marks: vec![],
                },
                Panel {
                    y_label: "|u_c| (N)",
                    series: vec![series("|u_c|", COLORS[4], &|r| r.uc_norm)],
                    marks: vec![],
                },
            ],
        )?;
        // The orientation, where the controller commanded it (the LWR4+).
        if cycle.rows.iter().any(|r| r.k_r > 0.0) {
            let start = cycle.rows[0].q;
            let k_r_max = config.controller.rotation.k_max;
            stacked(
                &dir.join(format!("{prefix}orientation.png")),
                "Orientation: turn, error, rotational stiffness and the person's moment",
                "t (s)",
                &[
                    Panel {
                        y_label: "turn from start (deg)",
                        series: vec![series("angle", COLORS[0], &|r| {
                            r.q.angle_to(&start).to_degrees()
                        })],
                        marks: vec![],
                    },
                    Panel {
                        y_label: "|e_r| (deg)",
                        series: vec![series("|e_r|", COLORS[2], &|r| {
                            r.q.angle_to(&r.q_d).to_degrees()
                        })],
                        marks: vec![],
                    },
                    Panel {
                        y_label: "k_r (Nm/rad)",
                        series: vec![series("k_r", COLORS[1], &|r| r.k_r)],
                        marks: vec![(k_r_max, "k_max")],
                    },
                    Panel {
                        y_label: "|M_h| (Nm)",
                        series: vec![series("|M_h| true", COLORS[3], &|r| r.mh.norm())],
                        marks: vec![],
                    },
                ],
            )?;
        }
    }
    let to3 = |v: &control::Vec3| [v.x, v.y, v.z];
    let mut lines = vec![(
        "demonstration",
        every(output.demonstration.positions(), 10)
            .iter()
            .map(to3)
            .collect::<Vec<_>>(),
        COLORS[3],
    )];
    for (n, cycle) in output.cycles.iter().enumerate() {
        let label = match (n, many) {
            (0, false) => "executed p",
            (0, true) => "cycle 1 p",
            _ => "cycle 2 p",
        };
        if n == 0 {
            lines.push((
                "DMP p_d",
                every(&cycle.rows, 10).iter().map(|r| to3(&r.pd)).collect(),
                COLORS[1],
            ));
        }
        lines.push((
            label,
            every(&cycle.rows, 10).iter().map(|r| to3(&r.p)).collect(),
            COLORS[if n == 0 { 0 } else { 2 }],
        ));
    }
    paths(
        &dir.join("path.png"),
        "Paths: demonstrated, DMP reference, executed (Fig. 5)",
        &[("x (m)", "y (m)", 0, 1), ("y (m)", "z (m)", 1, 2)],
        &lines,
    )?;
    Ok(())
}
