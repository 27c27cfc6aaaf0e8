//! `phri sim report` and `phri sim sweep`: the studies of `sim::study`, run in parallel on
//! every core, printed as the tables of docs/reproduction.md or written as sweep.csv and
//! a heat map.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use clap::{Args, Subcommand};
use control::TimingLaw;
use control::{ControllerParams, StiffnessParams};
use sim::scenario::ReorientFigures;
use sim::study::{
    Candidate, LawFigures, OrientationFigures, PaperFigures, STUDY_RATIOS, SensingFigures,
    SmoothnessFigures, SweepResult, law_figures, orientation_figures, paper_figures,
    reorient_figures, sensing_figures, smoothness_figures, sweep_grid, sweep_model,
    sweep_point_with,
};

use super::sim::parse_law;
use super::{CliError, write_atomically};

#[derive(Debug, Subcommand)]
pub(super) enum Study {
    /// Print the reproduction tables of docs/reproduction.md: every timing law at 0, 5 and
    /// 10 % residual friction, the repair with a perfect sensor, and the paper's figures beside
    /// the literal law's.
    Report(ReportArgs),
    /// Run a grid of (residual friction, user speed ratio, n_y, law) and write sweep.csv and
    /// sweep.png (heat maps of the cycle-duration and synchronization errors and of the
    /// synchronization's smoothness).
    Sweep(SweepArgs),
}

#[derive(Debug, Args)]
pub(super) struct ReportArgs {
    /// Worker threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Debug, Args)]
pub(super) struct SweepArgs {
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Timing laws, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "robust,synchronized", value_parser = parse_law)]
    law: Vec<TimingLaw>,
    /// Residual joint friction levels (fractions of the identified values), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1")]
    friction: Vec<f64>,
    /// Gains n_y of eq. (6), s/m^2, comma-separated.
    #[arg(long = "n-y", value_delimiter = ',', default_value = "1e4,1e5,1e6")]
    n_y: Vec<f64>,
    /// User speed ratios, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0.6,0.8,1.25,1.5")]
    ratio: Vec<f64>,
    /// Skip the heat-map PNG.
    #[arg(long)]
    no_figures: bool,
    /// Worker threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

pub(super) fn run_cli(study: Study) -> Result<(), CliError> {
    match study {
        Study::Report(args) => {
            print!("{}", report(threads(args.threads)?));
            Ok(())
        }
        Study::Sweep(args) => sweep(&args),
    }
}

fn threads(requested: Option<usize>) -> Result<usize, CliError> {
    match requested {
        Some(0) => Err(CliError::Input("--threads must be at least 1".into())),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// `f` over `items` on `threads` workers; results in the items' order.
fn parallel<T: Sync, R: Send>(items: &[T], threads: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.min(items.len()).max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        // Every index below the length was taken by exactly one worker.
        .map(|r| r.expect("every item computed"))
        .collect()
}

/// The report: five Markdown tables, exactly as docs/reproduction.md shows them.
pub(super) fn report(threads: usize) -> String {
    let mut cases = Vec::new();
    for law in [
        TimingLaw::Robust,
        TimingLaw::Synchronized,
        TimingLaw::PhaseStopping,
    ] {
        for friction in [0.0, 0.05, 0.1] {
            cases.push((law, friction));
        }
    }
    let laws: Vec<LawFigures> = parallel(&cases, threads, |&(law, f)| law_figures(law, f));
    let sensing: Vec<SensingFigures> = parallel(&[false, true], threads, |&p| sensing_figures(p));
    let paper: Vec<PaperFigures> = parallel(&[0.0, 0.05], threads, |&f| paper_figures(f));
    let noise = [(0.0, 0.0), (0.05, 0.1), (0.2, 0.5)];
    let orientation: Vec<OrientationFigures> =
        parallel(&noise, threads, |&(mm, deg)| orientation_figures(mm, deg));
    let reorient: Vec<(f64, ReorientFigures)> =
        parallel(&[0.0, 0.05, 0.1], threads, |&f| (f, reorient_figures(f)));
    let mut smooth_cases = Vec::new();
    for candidate in [
        Candidate {
            law: TimingLaw::Robust,
            observer_hz: 0.0,
        },
        Candidate {
            law: TimingLaw::Synchronized,
            observer_hz: 0.0,
        },
        Candidate {
            law: TimingLaw::Synchronized,
            observer_hz: 1.0,
        },
    ] {
        for friction in [0.0, 0.05, 0.15] {
            smooth_cases.push((candidate, friction));
        }
    }
    let n_y = ControllerParams::default().timing.n_y;
    let smooth: Vec<SmoothnessFigures> = parallel(&smooth_cases, threads, |&(c, f)| {
        smoothness_figures(c, f, n_y)
    });

    let mut out = String::new();
    out.push_str(
        "| law | residual friction | autonomous: largest \\|tau / tau_s - 1\\| | autonomous: cycle (s) \
         | faster user 1.5x: speed ratio | slower user 0.6x: speed ratio | repair: phase in the hold's \
         last second (% of free motion) | repair: k min / end (N/m) | repair: tank (J) | repair: duration (s) \
         | untouched run retrained: tau_s (s) | its path from the demonstration, RMS (mm) \
         | 5 untouched cycles: duration drift |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    out.push_str(
        "| paper (TABLE I, LWR4+) | real arm | constant (Fig. 4b) | 13.7 | synchronizes (Fig. 1) \
         | synchronizes | stopped (Fig. 8a) | drops, rises after release (Fig. 6) | stores, releases (Fig. 9) \
         | 15.8 | | | |\n",
    );
    for l in &laws {
        let finished = if l.autonomous_finished {
            ""
        } else {
            " (not finished)"
        };
        let _ = writeln!(
            out,
            "| {} | {:.0} % | {:.2} % | {:.2}{} | {:.3} | {:.3} | {:.1} % | {:.0} / {:.0} | {:.3} to {:.3} | {:.2} | {:.2} | {:.2} | {:+.2} % |",
            l.law.as_str(),
            l.friction * 100.0,
            l.autonomous_tau_percent,
            l.autonomous_duration_s,
            finished,
            l.faster_speed_ratio,
            l.slower_speed_ratio,
            l.hold_phase_percent,
            l.k_min,
            l.k_final,
            l.tank_j.0,
            l.tank_j.1,
            l.repair_duration_s,
            l.retrained_tau_s,
            l.retrained_rms_mm,
            l.five_cycle_drift_percent,
        );
    }
    out.push('\n');
    out.push_str(
        "| repair (robust law, no residual friction) | k below k_max / 2 at (s) | k at 5 s (N/m) | k min (N/m) | duration (s) |\n",
    );
    out.push_str("|---|---|---|---|---|\n");
    for s in &sensing {
        let name = if s.perfect {
            "perfect force sensor, dead band 0"
        } else {
            "default: 1.5 N noise, bias, 5 N dead band"
        };
        let _ = writeln!(
            out,
            "| {name} | {:.2} | {:.0} | {:.0} | {:.2} |",
            s.k_below_half_s, s.k_at_5_s, s.k_min, s.duration_s
        );
    }
    out.push('\n');
    out.push_str(&paper_table(&paper));
    out.push('\n');
    out.push_str(
        "| orientation DMP: the reference path turning 60 degrees about a tilted axis, with a 20 degree \
         excursion that returns, 13.7 s at 1 kHz | replay from the hidden profile, RMS (deg) \
         | replay from the noisy samples, RMS (deg) | position from the hidden path, RMS (mm) |\n",
    );
    out.push_str("|---|---|---|---|\n");
    for o in &orientation {
        let name = match (o.noise_mm, o.noise_deg) {
            (0.0, 0.0) => "samples without noise".to_string(),
            (0.05, 0.1) => {
                "0.05 mm and 0.1 deg of noise per axis (target: within 0.5 deg)".to_string()
            }
            (mm, deg) => format!("{mm} mm and {deg} deg of noise per axis"),
        };
        let _ = writeln!(
            out,
            "| {name} | {:.3} | {:.3} | {:.3} |",
            o.replay_deg, o.samples_deg, o.position_mm
        );
    }
    out.push('\n');
    out.push_str(
        "| `reorient`: a 30 degree twist from 3 s, let go at 7 s (robust law, LWR4+) | turn (deg) \
         | k_r at the grasp / min / end (Nm/rad) | tank (J) | duration (s) \
         | cycle 2: orientation from cycle 1, RMS (deg; target 1) | cycle 2: path from cycle 1, RMS (mm) |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|\n");
    for (friction, r) in &reorient {
        let _ = writeln!(
            out,
            "| {:.0} % residual friction | {:.1} | {:.0} / {:.2} / {:.0} | {:.3} to {:.3} | {:.2}{} | {:.2} | {:.2} |",
            friction * 100.0,
            r.twist_peak_deg,
            r.k_r_at_grasp,
            r.k_r_min,
            r.k_r_final,
            r.tank_min_j,
            r.tank_max_j,
            r.duration_s,
            if r.finished && r.cycle2_finished {
                ""
            } else {
                " (not finished)"
            },
            r.cycle2_rms_to_cycle1_orientation_deg,
            r.cycle2_rms_to_cycle1_path_mm,
        );
    }
    out.push('\n');
    out.push_str(&smoothness_table(&smooth));
    out
}

/// The synchronization study (issue 31): each candidate's untouched cycle and its users at
/// 0.4 to 3 times the demonstrated speed, over the middle half of each guided window, every
/// figure from the trace's phase.
fn smoothness_table(rows: &[SmoothnessFigures]) -> String {
    let ratios = STUDY_RATIOS.map(|r| format!("{r}")).join(" / ");
    let mut out = format!(
        "| synchronization (LWR4+, n_y 1e5) | residual friction | untouched cycle vs tau_s \
         | users {ratios}: worst mean speed ratio error | worst standard deviation (% of the user's ratio) \
         | lowest period (x the user's ratio) | most periods stopped | the person's mean force (N), each user |\n"
    );
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let forces: Vec<String> = r
            .users
            .iter()
            .map(|u| format!("{:.2}", u.force_n.0))
            .collect();
        let _ = writeln!(
            out,
            "| `{}` | {:.0} % | {:+.2} % | {:.2} % | {:.1} % | {:.2} | {:.1} % | {} |",
            r.candidate.name(),
            r.friction * 100.0,
            r.free_duration_error_percent,
            r.worst_mean_error_percent(),
            r.worst_std_percent(),
            r.lowest_ratio(),
            r.most_stopped_percent(),
            forces.join(" / "),
        );
    }
    out
}

/// When k first reaches k_max from k(0) with no force and no error, in closed form: (14)-(15)
/// give dk/dt = k_f (sqrt k + w_min), so t = (2 / k_f) [u - w_min ln(u + w_min)] between
/// u = sqrt k(0) and sqrt k_max.
fn k_max_closed_form_s(p: &StiffnessParams) -> f64 {
    let (u0, u1) = (p.k_init.sqrt(), p.k_max.sqrt());
    2.0 * ((u1 - u0) - p.w_min * ((u1 + p.w_min) / (u0 + p.w_min)).ln()) / p.k_f
}

/// The paper's figures beside the literal law's, with no and with the default residual
/// friction: one row per figure.
fn paper_table(paper: &[PaperFigures]) -> String {
    let closed_form = k_max_closed_form_s(&ControllerParams::default().stiffness);
    type Row = (&'static str, String, Box<dyn Fn(&PaperFigures) -> String>);
    let rows: Vec<Row> = vec![
        (
            "tracking error without interaction (Fig. 3)",
            "\"in the region of one mm\"".into(),
            Box::new(|f| {
                format!(
                    "RMS {:.3} mm, max {:.3} mm",
                    f.autonomous.tracking_error_rms_mm, f.autonomous.tracking_error_max_mm
                )
            }),
        ),
        (
            "k reaches k_max (Fig. 4)",
            format!("\"after 2 sec\" (closed form of (14)-(15): {closed_form:.3} s)"),
            Box::new(|f| match f.autonomous.k_max_reached_s {
                Some(t) => format!("{t:.3} s"),
                None => "never".into(),
            }),
        ),
        (
            "tau without interaction (Fig. 4b)",
            "constant at 13.7 s".into(),
            Box::new(|f| {
                let a = &f.autonomous;
                format!(
                    "{:.1} to {:.1} s; the cycle lasts {:.2} s{}",
                    a.tau_min_s,
                    a.tau_max_s,
                    a.duration_s,
                    if a.finished { "" } else { " (not finished)" }
                )
            }),
        ),
        (
            "tau during the hold (Fig. 8b)",
            "\"very large, beyond the figure range\"".into(),
            Box::new(|f| format!("up to {:.0} s", f.retrain.repair.tau_max_s)),
        ),
        (
            "phase during the hold (Fig. 8a)",
            "stopped".into(),
            Box::new(|f| {
                format!(
                    "moves {:.1} % of its free-motion rate in 1 s",
                    f.retrain.repair.hold_phase_percent
                )
            }),
        ),
        (
            "stiffness while guiding (Fig. 6)",
            "drops, rises after release".into(),
            Box::new(|f| {
                let r = &f.retrain.repair;
                format!(
                    "min {:.0} N/m, {:.0} N/m at release, {:.0} N/m at the end",
                    r.k_min, r.k_at_release, r.k_final
                )
            }),
        ),
        (
            "duration of the modified run",
            "15.8 s (against 13.7 s)".into(),
            Box::new(|f| format!("{:.2} s", f.retrain.repair.duration_s)),
        ),
        (
            "tank (Fig. 9)",
            "stores while the error grows, releases as it shrinks".into(),
            Box::new(|f| {
                let r = &f.retrain.repair;
                format!("{:.3} to {:.3} J", r.tank_min_j, r.tank_max_j)
            }),
        ),
        (
            "faster user, 1.5x (Fig. 1)",
            "tau synchronizes".into(),
            Box::new(|f| format!("tau_s / tau = {:.3}", f.users.0.tau_s_over_tau_mean)),
        ),
        (
            "slower user, 0.6x",
            "tau synchronizes".into(),
            Box::new(|f| format!("tau_s / tau = {:.3}", f.users.1.tau_s_over_tau_mean)),
        ),
        (
            "cycle 2 of `retrain` reproduces the modified path",
            "(the method's claim)".into(),
            Box::new(|f| {
                let r = &f.retrain;
                format!(
                    "RMS {:.2} mm from cycle 1's path ({:.1} mm from the original); cycle 2 lasts {:.2} s",
                    r.cycle2_rms_to_cycle1_path_mm,
                    r.cycle2_rms_to_original_path_mm,
                    r.cycle2_duration_s
                )
            }),
        ),
        (
            "`teach`: replay of a kinesthetic demonstration",
            "(not in the paper)".into(),
            Box::new(|f| {
                format!(
                    "RMS {:.2} mm from the recording",
                    f.teach.replay_rms_to_recorded_mm
                )
            }),
        ),
    ];
    let mut out = String::from("| paper's figure (the literal law) | paper |");
    for f in paper {
        let _ = write!(out, " {:.0} % residual friction |", f.friction * 100.0);
    }
    out.push('\n');
    out.push_str("|---|---|");
    out.push_str(&"---|".repeat(paper.len()));
    out.push('\n');
    for (name, claim, figure) in &rows {
        let _ = write!(out, "| {name} | {claim} |");
        for f in paper {
            let _ = write!(out, " {} |", figure(f));
        }
        out.push('\n');
    }
    out
}

fn check_grid(args: &SweepArgs) -> Result<(), CliError> {
    let bad = |what: &str, v: f64| CliError::Input(format!("--{what} = {v} is outside its range"));
    if args.law.is_empty()
        || args.friction.is_empty()
        || args.n_y.is_empty()
        || args.ratio.is_empty()
    {
        return Err(CliError::Input(
            "every grid axis needs at least one value".into(),
        ));
    }
    for &f in &args.friction {
        if !(0.0..=1.0).contains(&f) {
            return Err(bad("friction", f));
        }
    }
    for &n in &args.n_y {
        if !(0.0..=1e9).contains(&n) {
            return Err(bad("n-y", n));
        }
    }
    for &r in &args.ratio {
        if !(r > 0.05 && r <= 5.0) {
            return Err(bad("ratio", r));
        }
    }
    Ok(())
}

fn sweep(args: &SweepArgs) -> Result<(), CliError> {
    check_grid(args)?;
    let threads = threads(args.threads)?;
    let points = sweep_grid(&args.law, &args.friction, &args.n_y, &args.ratio);
    // Learned once: no swept parameter changes the model.
    let learning = Instant::now();
    let model = sweep_model();
    let learned_in = learning.elapsed().as_secs_f64();
    let start = Instant::now();
    let results: Vec<SweepResult> = parallel(&points, threads, |&p| sweep_point_with(&model, p));
    let wall = start.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out).map_err(|e| {
        CliError::Input(format!(
            "{}: cannot create the directory: {e}",
            args.out.display()
        ))
    })?;
    write_atomically(&args.out.join("sweep.csv"), sweep_csv(&results).as_bytes())?;
    if !args.no_figures {
        let axes = super::SweepAxes {
            laws: &args.law,
            frictions: &args.friction,
            n_ys: &args.n_y,
        };
        crate::plot::sweep_heat_maps(&args.out.join("sweep.png"), &axes, &results)
            .map_err(CliError::Other)?;
    }
    let simulated: f64 = results.iter().map(|r| r.simulated_s).sum();
    println!(
        "{} runs, {simulated:.0} s simulated in {wall:.1} s on {threads} thread(s): {:.0}x real time per thread (the model learned once before, in {:.1} ms) -> {}",
        results.len(),
        simulated / wall / threads as f64,
        learned_in * 1e3,
        args.out.display()
    );
    Ok(())
}

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// One row per run: the parameters and the figures of merit.
pub(super) fn sweep_csv(results: &[SweepResult]) -> String {
    let mut out = String::from(
        "law,friction,n_y,user_ratio,scenario,duration_s,finished,duration_error_percent,speed_ratio,sync_error_percent,speed_ratio_std_percent,stopped_percent,force_mean_n\n",
    );
    for r in results {
        let p = r.point;
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.law.as_str(),
            p.friction,
            p.n_y,
            p.user_ratio.map_or(String::new(), |v| v.to_string()),
            if p.user_ratio.is_some() {
                "user"
            } else {
                "autonomous"
            },
            r.duration_s,
            r.finished,
            cell(r.duration_error_percent),
            cell(r.speed_ratio),
            cell(r.sync_error_percent),
            cell(r.speed_ratio_std_percent),
            cell(r.stopped_percent),
            cell(r.force_mean_n),
        );
    }
    out
}
