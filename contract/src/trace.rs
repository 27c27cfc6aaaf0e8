//! The trace: one row per control period with the columns docs/reproduction.md names, as
//! `phri sim` writes trace.csv and the server exports a run
//! (`GET /api/runs/{id}/trace`).

use crate::state::Sample;

/// How many columns a trace has.
pub const TRACE_WIDTH: usize = 39;

/// The trace columns, in order: the paper's signals, then the orientation's (issue 17).
pub const TRACE_COLUMNS: [&str; TRACE_WIDTH] = [
    "t", "x", "tau", "xi", "k", "beta", "tank", "p_x", "p_y", "p_z", "pd_x", "pd_y", "pd_z",
    "vd_x", "vd_y", "vd_z", "v_x", "v_y", "v_z", "f_x", "f_y", "f_z", "fh_x", "fh_y", "fh_z",
    "uc_norm", "q_w", "q_x", "q_y", "q_z", "qd_w", "qd_x", "qd_y", "qd_z", "err_r", "k_r", "mh_x",
    "mh_y", "mh_z",
];

/// One row of the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// Phase x.
    pub x: f64,
    /// Duration tau, s.
    pub tau: f64,
    /// xi of eq. (6).
    pub xi: f64,
    /// Added stiffness k, N/m.
    pub k: f64,
    /// beta of the tank.
    pub beta: f64,
    /// Tank energy p_t, J.
    pub tank: f64,
    /// Measured end-effector position, m.
    pub p: [f64; 3],
    /// Desired position (the DMP's y), m.
    pub pd: [f64; 3],
    /// Desired velocity (the DMP's y_dot), m/s.
    pub vd: [f64; 3],
    /// Measured end-effector velocity, m/s.
    pub v: [f64; 3],
    /// The force entering eq. (14), after conditioning, N.
    pub f: [f64; 3],
    /// The human's force: the true one in the simulator, the external force estimate on a
    /// robot, N.
    pub fh: [f64; 3],
    /// |u_c|, N.
    pub uc_norm: f64,
    /// Measured orientation, a unit quaternion `[w, x, y, z]`; NaN when the robot reports
    /// none.
    pub q: [f64; 4],
    /// Desired orientation `q_d`, the same; NaN when the controller does not command it.
    pub qd: [f64; 4],
    /// Orientation error `|e_r|`, rad (0 when not commanded).
    pub err_r: f64,
    /// Added rotational stiffness `k_r`, Nm/rad (0 when not commanded).
    pub k_r: f64,
    /// The human's moment: the true one in the simulator, the external moment estimate on a
    /// robot, Nm.
    pub mh: [f64; 3],
}

impl TracePoint {
    /// A recorded sample as a trace row, its time counted from `t0`.
    pub fn from_sample(s: &Sample, t0: f64) -> Self {
        Self {
            t: s.t - t0,
            x: s.x,
            tau: s.tau,
            xi: s.xi,
            k: s.k,
            beta: s.beta,
            tank: s.tank,
            p: s.p,
            pd: s.p_d,
            vd: s.v_d,
            v: s.v,
            f: s.f,
            fh: s.f_ext,
            uc_norm: s.uc_norm,
            q: s.orientation.unwrap_or([f64::NAN; 4]),
            qd: s.orientation_d.unwrap_or([f64::NAN; 4]),
            err_r: s.err_r,
            k_r: s.k_r,
            mh: s.m_ext,
        }
    }

    /// The values in the order of [`TRACE_COLUMNS`].
    pub fn values(&self) -> [f64; TRACE_WIDTH] {
        let mut out = [0.0; TRACE_WIDTH];
        out[..7].copy_from_slice(&[
            self.t, self.x, self.tau, self.xi, self.k, self.beta, self.tank,
        ]);
        for (i, v) in [self.p, self.pd, self.vd, self.v, self.f, self.fh]
            .iter()
            .enumerate()
        {
            out[7 + 3 * i..10 + 3 * i].copy_from_slice(v);
        }
        out[25] = self.uc_norm;
        out[26..30].copy_from_slice(&self.q);
        out[30..34].copy_from_slice(&self.qd);
        out[34] = self.err_r;
        out[35] = self.k_r;
        out[36..39].copy_from_slice(&self.mh);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_value_lands_under_its_column() {
        let s = Sample {
            t: 10.5,
            x: 0.5,
            tau: 13.7,
            xi: 0.1,
            k: 900.0,
            beta: 1.0,
            tank: 2.0,
            p: [1.0, 2.0, 3.0],
            p_d: [4.0, 5.0, 6.0],
            v_d: [7.0, 8.0, 9.0],
            v: [10.0, 11.0, 12.0],
            f: [13.0, 14.0, 15.0],
            f_ext: [16.0, 17.0, 18.0],
            uc_norm: 19.0,
            orientation: Some([0.5, 0.5, 0.5, 0.5]),
            orientation_d: Some([1.0, 0.0, 0.0, 0.0]),
            err_r: 0.25,
            k_r: 40.0,
            m_ext: [20.0, 21.0, 22.0],
            ..Sample::default()
        };
        let row = TracePoint::from_sample(&s, 0.5).values();
        let at = |c: &str| row[TRACE_COLUMNS.iter().position(|n| *n == c).unwrap()];
        for (column, want) in [
            ("t", 10.0),
            ("tau", 13.7),
            ("tank", 2.0),
            ("p_x", 1.0),
            ("pd_z", 6.0),
            ("vd_y", 8.0),
            ("v_x", 10.0),
            ("f_z", 15.0),
            ("fh_x", 16.0),
            ("fh_z", 18.0),
            ("uc_norm", 19.0),
            ("q_w", 0.5),
            ("q_z", 0.5),
            ("qd_w", 1.0),
            ("qd_x", 0.0),
            ("err_r", 0.25),
            ("k_r", 40.0),
            ("mh_x", 20.0),
            ("mh_z", 22.0),
        ] {
            assert_eq!(at(column), want, "{column}");
        }
        // No orientation reported: NaN, which the CSV writers leave empty.
        let bare = TracePoint::from_sample(&Sample::default(), 0.0).values();
        assert!(bare[26..34].iter().all(|v| v.is_nan()));
    }
}
