//! What each of the controller's parameters is, for the people who set them: its unit, its
//! allowed range and a line of help, by the dotted path of the configuration files and the
//! REST API. One table: the dashboard's gains form is generated from it
//! (`dashboard/src/gains_meta.ts`, control/tests/params_doc.rs), config/controller.toml's
//! comments are checked against it, and so is [`crate::ControllerParams::validate`]: every
//! constant bound of the table is the one validation enforces, bracket for bracket.

/// One parameter of [`crate::ControllerParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDoc {
    /// Dotted path, e.g. `stiffness.k_max`.
    pub path: &'static str,
    /// Unit, ASCII (`sqrt(N/m)/s`, `N s/m`); empty for a word or a switch.
    pub unit: &'static str,
    /// The allowed range as a person reads it, the other parameters it depends on included
    /// (`(0, 5000 - k_c]`), or the choices (`hard | smooth`).
    pub range: &'static str,
    /// The constant lower bound of the range, if any.
    pub min: Option<f64>,
    /// The constant upper bound of the range, if any.
    pub max: Option<f64>,
    /// What it does, with the paper's equation in parentheses.
    pub help: &'static str,
    /// The choices of a parameter that is one of a few words.
    pub options: &'static [&'static str],
}

const fn num(
    path: &'static str,
    unit: &'static str,
    range: &'static str,
    min: Option<f64>,
    max: Option<f64>,
    help: &'static str,
) -> ParamDoc {
    ParamDoc {
        path,
        unit,
        range,
        min,
        max,
        help,
        options: &[],
    }
}

const fn word(
    path: &'static str,
    range: &'static str,
    options: &'static [&'static str],
    help: &'static str,
) -> ParamDoc {
    ParamDoc {
        path,
        unit: "",
        range,
        min: None,
        max: None,
        help,
        options,
    }
}

/// Every parameter but `tank.switching` (a tagged choice with its own bands, documented on
/// [`crate::TankSwitching`]), in config/controller.toml's order.
pub const PARAM_DOCS: &[ParamDoc] = &[
    word(
        "timing.law",
        "robust | synchronized | phase_stopping | fixed",
        &["robust", "synchronized", "phase_stopping", "fixed"],
        "which law drives the DMP's time",
    ),
    num(
        "timing.a_tau",
        "1/s",
        "(0, 1e5]",
        Some(0.0),
        Some(1e5),
        "how fast tau follows its target (5)",
    ),
    num(
        "timing.n_y",
        "s/m^2",
        "[0, 1e9]",
        Some(0.0),
        Some(1e9),
        "gain of xi (6); 0.1 mm lag at 5 cm/s moves xi by 0.5",
    ),
    num(
        "timing.eps",
        "1",
        "(0, 1e-3]",
        Some(0.0),
        Some(1e-3),
        "epsilon of (5)",
    ),
    num(
        "timing.lag_band",
        "m",
        "[0, 0.05]",
        Some(0.0),
        Some(0.05),
        "along-path lead or lag the robust law ignores",
    ),
    num(
        "timing.touch_hold",
        "s",
        "[0, 10]",
        Some(0.0),
        Some(10.0),
        "the band is closed for a lag while a person's force is felt and this long after",
    ),
    num(
        "timing.touch_force",
        "N",
        "[0, 100]",
        Some(0.0),
        Some(100.0),
        "a change of the force estimate this large from its tared level is a touch too, and of the moment estimate at lambda_2's ratio (0: off)",
    ),
    num(
        "timing.tau_min_ratio",
        "1",
        "(0, 1)",
        Some(0.0),
        Some(1.0),
        "tau >= ratio tau_s (0.1: at most 10x faster than demonstrated)",
    ),
    num(
        "timing.tau_max_ratio",
        "1",
        "(1, 1e9]",
        Some(1.0),
        Some(1e9),
        "tau <= ratio tau_s (1e4: the phase practically stopped)",
    ),
    num(
        "timing.n_x",
        "1/m",
        "[0, 1e6]",
        Some(0.0),
        Some(1e6),
        "phase-stopping gain, used only by \"phase_stopping\"",
    ),
    num(
        "stiffness.k_max",
        "N/m",
        "(0, 5000 - k_c]",
        Some(0.0),
        None,
        "largest added stiffness (13)",
    ),
    num(
        "stiffness.k_f",
        "sqrt(N/m)/s",
        "[0, 1e4]",
        Some(0.0),
        Some(1e4),
        "rate gain (14)",
    ),
    num(
        "stiffness.w_min",
        "sqrt(N/m)",
        "[0, 1e4]",
        Some(0.0),
        Some(1e4),
        "minimum rise rate at k = 0 (15)",
    ),
    num(
        "stiffness.lambda_1",
        "m",
        "(0, 10]",
        Some(0.0),
        Some(10.0),
        "tracking-error threshold (14)",
    ),
    num(
        "stiffness.lambda_2",
        "N",
        "(0, 1e4]",
        Some(0.0),
        Some(1e4),
        "force threshold (14)",
    ),
    num(
        "stiffness.k_init",
        "N/m",
        "[0, k_max]",
        Some(0.0),
        None,
        "k at the start of a cycle",
    ),
    num(
        "force_filter.cutoff_hz",
        "Hz",
        "[0, 1000]",
        Some(0.0),
        Some(1000.0),
        "first-order low-pass, 0 = off",
    ),
    num(
        "force_filter.dead_band",
        "N",
        "[0, 100]",
        Some(0.0),
        Some(100.0),
        "radial dead band",
    ),
    num("tank.initial", "J", "[0, max]", Some(0.0), None, "p_t(0)"),
    num(
        "tank.max",
        "J",
        "(0, 1e4]",
        Some(0.0),
        Some(1e4),
        "upper bound of p_t",
    ),
    num(
        "impedance.k_c",
        "N/m",
        "(0, 5000 - k_max]",
        Some(0.0),
        None,
        "k_c + k_max at most 5000 (LWR4+)",
    ),
    num(
        "impedance.d_d",
        "N s/m",
        "each (0, 2 sqrt((k_c + k_max) 7.4 kg)] and >= 0.1 sqrt((k_c + k_max) 7.4 kg)",
        Some(0.0),
        None,
        "damping ratio 0.05 to 1",
    ),
    word(
        "impedance.feedforward",
        "true | false",
        &[],
        "add Lambda p_d_ddot + C p_d_dot when a model is given",
    ),
    num(
        "impedance.observer_hz",
        "Hz",
        "[0, 20]",
        Some(0.0),
        Some(20.0),
        "disturbance observer's bandwidth; 0 is off",
    ),
    num(
        "impedance.observer_cap",
        "N",
        "(0, 40]",
        Some(0.0),
        Some(40.0),
        "largest force the observer commands",
    ),
    num(
        "finish.goal_tolerance",
        "m",
        "(0, 1]",
        Some(0.0),
        Some(1.0),
        "reference this close to the goal ...",
    ),
    num(
        "finish.speed_tolerance",
        "m/s",
        "(0, 10]",
        Some(0.0),
        Some(10.0),
        "... and this slow, with the phase at exp(-a_x)",
    ),
    num(
        "rotation.k_c",
        "Nm/rad",
        "(0, 300 - k_max]",
        Some(0.0),
        None,
        "constant rotational stiffness (10)",
    ),
    num(
        "rotation.d",
        "Nm s/rad",
        "(0, 0.14]",
        Some(0.0),
        Some(0.14),
        "rotational damping (link 7 sampled at 1 kHz)",
    ),
    num(
        "rotation.k_max",
        "Nm/rad",
        "(0, 300) and k_c + k_max <= 2000 d",
        Some(0.0),
        Some(300.0),
        "largest added stiffness (13)",
    ),
    num(
        "rotation.k_f",
        "sqrt(Nm/rad)/s",
        "[0, 1e4]",
        Some(0.0),
        Some(1e4),
        "rate gain (14)",
    ),
    num(
        "rotation.w_min",
        "sqrt(Nm/rad)",
        "[0, 1e4]",
        Some(0.0),
        Some(1e4),
        "minimum rise rate at k = 0 (15)",
    ),
    num(
        "rotation.lambda_1",
        "rad",
        "(0, 3.2]",
        Some(0.0),
        Some(3.2),
        "orientation-error threshold (14)",
    ),
    num(
        "rotation.lambda_2",
        "Nm",
        "(0, 1e3]",
        Some(0.0),
        Some(1e3),
        "moment threshold (14)",
    ),
    num(
        "rotation.k_init",
        "Nm/rad",
        "[0, k_max]",
        Some(0.0),
        None,
        "k at the start of a cycle",
    ),
    num(
        "rotation.dead_band",
        "Nm",
        "[0, 100]",
        Some(0.0),
        Some(100.0),
        "the moment's dead band (after force_filter's low-pass)",
    ),
    num(
        "rotation.weight",
        "m/rad",
        "[0, 10]",
        Some(0.0),
        Some(10.0),
        "a rad along the turn counts as this along the path (6)",
    ),
];

/// One band of the smooth `tank.switching` ([`crate::TankSwitching::Smooth`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandDoc {
    /// The field, e.g. `band_low`.
    pub key: &'static str,
    /// Unit, ASCII.
    pub unit: &'static str,
    /// The allowed range.
    pub range: &'static str,
    /// What it does.
    pub help: &'static str,
}

/// The kinds of `tank.switching`, as its `kind` tag spells them.
pub const SWITCHING_KINDS: &[&str] = &["hard", "smooth"];

/// The smooth kind's bands (their defaults are [`crate::TankSwitching::Smooth`]'s).
pub const SWITCHING_BANDS: &[BandDoc] = &[
    BandDoc {
        key: "band_low",
        unit: "J",
        range: "(0, max)",
        help: "below this the tank is treated as empty",
    },
    BandDoc {
        key: "band_high",
        unit: "J",
        range: "(0, max)",
        help: "this far below the top it is treated as full",
    },
    BandDoc {
        key: "band_power",
        unit: "W",
        range: "(0, 1e3]",
        help: "power band of beta's blend",
    },
];

/// The entry of `path`.
pub fn param_doc(path: &str) -> Option<&'static ParamDoc> {
    PARAM_DOCS.iter().find(|d| d.path == path)
}

/// config/controller.toml's comment for the entry: `unit, range: help` (`range: help`
/// without a unit).
pub fn toml_comment(doc: &ParamDoc) -> String {
    if doc.unit.is_empty() {
        format!("{}: {}", doc.range, doc.help)
    } else {
        format!("{}, {}: {}", doc.unit, doc.range, doc.help)
    }
}

/// `dashboard/src/gains_meta.ts`: the table as the dashboard's gains form reads it.
pub fn param_docs_typescript() -> String {
    let q = |s: &str| serde_json::to_string(s).expect("a string serializes");
    let n = |v: f64| serde_json::to_string(&v).expect("a finite bound serializes");
    let mut out = String::from(
        "// Generated from control/src/params_doc.rs: do not edit.\n\
         // `PHRI_BLESS=1 cargo test -p phri-control --test params_doc` regenerates it.\n\n\
         /** Unit, range and help of a controller parameter, by its dotted path. */\n\
         export interface Meta {\n  unit: string;\n  range: string;\n  help: string;\n  \
         /** The choices, for a parameter that is one of a few words. */\n  options?: string[];\n  \
         /** Constant bounds of a number (what the range's other-parameter bounds leave out is\n   \
         * the server's to check). */\n  min?: number;\n  max?: number;\n}\n\n\
         export const PARAMS: Record<string, Meta> = {\n",
    );
    for d in PARAM_DOCS {
        out.push_str(&format!(
            "  {}: {{ unit: {}, range: {}, help: {}",
            q(d.path),
            q(d.unit),
            q(d.range),
            q(d.help)
        ));
        if !d.options.is_empty() {
            let options: Vec<String> = d.options.iter().map(|o| q(o)).collect();
            out.push_str(&format!(", options: [{}]", options.join(", ")));
        }
        if let Some(min) = d.min {
            out.push_str(&format!(", min: {}", n(min)));
        }
        if let Some(max) = d.max {
            out.push_str(&format!(", max: {}", n(max)));
        }
        out.push_str(" },\n");
    }
    out.push_str("};\n\n");
    // The smooth kind's defaults, from what an empty smooth switching deserializes to.
    let smooth: crate::TankSwitching =
        serde_json::from_str(r#"{"kind": "smooth"}"#).expect("the smooth kind has defaults");
    let defaults = serde_json::to_value(smooth).expect("the switching serializes");
    out.push_str(
        "/** The tank's switching kinds and the smooth kind's bands with their defaults\n \
         * (control::TankSwitching). */\nexport const SWITCHING = {\n",
    );
    let kinds: Vec<String> = SWITCHING_KINDS.iter().map(|k| q(k)).collect();
    out.push_str(&format!("  kinds: [{}],\n  bands: [\n", kinds.join(", ")));
    for b in SWITCHING_BANDS {
        let default = defaults[b.key]
            .as_f64()
            .expect("every band has a numeric default");
        out.push_str(&format!(
            "    {{ key: {}, unit: {}, range: {}, default: {}, help: {} }},\n",
            q(b.key),
            q(b.unit),
            q(b.range),
            n(default),
            q(b.help)
        ));
    }
    out.push_str("  ],\n};\n");
    out
}
