//! A demonstrated movement: timestamped 3-D positions, validated, from arrays or CSV text.

use std::fmt;

use crate::Vec3;

/// Fewest samples a demonstration may have.
///
/// Velocity and acceleration come from local quadratic fits over neighbouring samples and
/// the kernels need data along the whole phase; below a few dozen samples neither is
/// meaningful.
pub const MIN_SAMPLES: usize = 30;

/// Where in the input a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Row {
    /// Zero-based index of a sample given as arrays (JSON).
    Sample(usize),
    /// One-based line of a CSV text (the header is line 1).
    Line(usize),
}

impl fmt::Display for Row {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Row::Sample(i) => write!(f, "sample {i}"),
            Row::Line(l) => write!(f, "line {l}"),
        }
    }
}

/// Why a demonstration was rejected. Each variant names the row and column it concerns.
#[derive(Debug, Clone, PartialEq)]
pub enum DemoError {
    /// The text has no header line.
    Empty,
    /// The header lacks one of `t, x, y, z`.
    MissingColumn {
        /// The absent column.
        name: &'static str,
    },
    /// The header has a column other than `t, x, y, z`, or one of them twice.
    UnexpectedColumn {
        /// The column's header text.
        name: String,
        /// One-based column number.
        column: usize,
    },
    /// A data line has the wrong number of cells.
    FieldCount {
        /// The line.
        at: Row,
        /// Cells expected (4).
        expected: usize,
        /// Cells found.
        found: usize,
    },
    /// A cell is not a number.
    NotANumber {
        /// The line.
        at: Row,
        /// The column name.
        column: &'static str,
        /// The cell text.
        text: String,
    },
    /// A value is NaN or infinite.
    NonFinite {
        /// The row.
        at: Row,
        /// The column name.
        column: &'static str,
    },
    /// Time is not strictly increasing (includes duplicate timestamps).
    TimeNotIncreasing {
        /// The row whose time is not after its predecessor's.
        at: Row,
        /// Its time, s.
        t: f64,
        /// The predecessor's time, s.
        previous: f64,
    },
    /// Fewer than [`MIN_SAMPLES`] samples.
    TooFewSamples {
        /// Samples given.
        found: usize,
        /// Samples needed.
        needed: usize,
    },
    /// First and last time are equal.
    ZeroDuration,
    /// `t` and positions have different lengths (array input).
    LengthMismatch {
        /// Number of times.
        times: usize,
        /// Number of positions.
        positions: usize,
    },
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DemoError::Empty => {
                write!(f, "the demonstration is empty: expected a header `t,x,y,z`")
            }
            DemoError::MissingColumn { name } => {
                write!(
                    f,
                    "line 1: the header has no column `{name}` (expected t,x,y,z)"
                )
            }
            DemoError::UnexpectedColumn { name, column } => write!(
                f,
                "line 1, column {column}: unexpected column `{name}` (expected exactly t,x,y,z)"
            ),
            DemoError::FieldCount {
                at,
                expected,
                found,
            } => {
                write!(f, "{at}: {found} cells, expected {expected}")
            }
            DemoError::NotANumber { at, column, text } => {
                write!(f, "{at}, column {column}: `{text}` is not a number")
            }
            DemoError::NonFinite { at, column } => {
                write!(f, "{at}, column {column}: value is NaN or infinite")
            }
            DemoError::TimeNotIncreasing { at, t, previous } => write!(
                f,
                "{at}: time {t} s is not after the previous sample's {previous} s (time must increase strictly)"
            ),
            DemoError::TooFewSamples { found, needed } => {
                write!(f, "{found} samples, at least {needed} needed")
            }
            DemoError::ZeroDuration => write!(f, "the demonstration has zero duration"),
            DemoError::LengthMismatch { times, positions } => {
                write!(f, "{times} times but {positions} positions")
            }
        }
    }
}

impl std::error::Error for DemoError {}

/// A validated demonstration: at least [`MIN_SAMPLES`] samples, finite, time strictly
/// increasing. Sampling may be non-uniform.
///
/// Time unit: s (any origin; training uses `t - t[0]`). Position unit: m, base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    t: Vec<f64>,
    p: Vec<Vec3>,
}

impl Demonstration {
    /// Validates samples given as arrays; errors name the zero-based sample.
    pub fn new(t: Vec<f64>, p: Vec<[f64; 3]>) -> Result<Self, DemoError> {
        if t.len() != p.len() {
            return Err(DemoError::LengthMismatch {
                times: t.len(),
                positions: p.len(),
            });
        }
        let rows: Vec<Row> = (0..t.len()).map(Row::Sample).collect();
        let p = p.into_iter().map(Vec3::from).collect();
        Self::validated(t, p, &rows)
    }

    /// Parses CSV text with the header `t,x,y,z` (columns in any order; seconds and
    /// metres). Blank lines are skipped; errors name the one-based line.
    pub fn from_csv(text: &str) -> Result<Self, DemoError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        let (_, header) = lines.next().ok_or(DemoError::Empty)?;
        const NAMES: [&str; 4] = ["t", "x", "y", "z"];
        let mut column_of = [usize::MAX; 4];
        let cells: Vec<&str> = header.split(',').map(str::trim).collect();
        for (c, cell) in cells.iter().enumerate() {
            match NAMES.iter().position(|n| n == cell) {
                Some(k) if column_of[k] == usize::MAX => column_of[k] = c,
                _ => {
                    return Err(DemoError::UnexpectedColumn {
                        name: (*cell).to_string(),
                        column: c + 1,
                    });
                }
            }
        }
        if let Some(k) = column_of.iter().position(|&c| c == usize::MAX) {
            return Err(DemoError::MissingColumn { name: NAMES[k] });
        }

        let mut t = Vec::new();
        let mut p = Vec::new();
        let mut rows = Vec::new();
        for (line, text) in lines {
            let at = Row::Line(line);
            let cells: Vec<&str> = text.split(',').map(str::trim).collect();
            if cells.len() != 4 {
                return Err(DemoError::FieldCount {
                    at,
                    expected: 4,
                    found: cells.len(),
                });
            }
            let mut v = [0.0; 4];
            for k in 0..4 {
                let cell = cells[column_of[k]];
                v[k] = cell.parse::<f64>().map_err(|_| DemoError::NotANumber {
                    at,
                    column: NAMES[k],
                    text: cell.chars().take(40).collect(),
                })?;
            }
            t.push(v[0]);
            p.push(Vec3::new(v[1], v[2], v[3]));
            rows.push(at);
        }
        Self::validated(t, p, &rows)
    }

    fn validated(t: Vec<f64>, p: Vec<Vec3>, rows: &[Row]) -> Result<Self, DemoError> {
        for (i, (&ti, pi)) in t.iter().zip(&p).enumerate() {
            if !ti.is_finite() {
                return Err(DemoError::NonFinite {
                    at: rows[i],
                    column: "t",
                });
            }
            for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
                if !pi[k].is_finite() {
                    return Err(DemoError::NonFinite {
                        at: rows[i],
                        column: name,
                    });
                }
            }
        }
        if t.len() >= 2 && t[t.len() - 1] == t[0] {
            return Err(DemoError::ZeroDuration);
        }
        for i in 1..t.len() {
            if t[i] <= t[i - 1] {
                return Err(DemoError::TimeNotIncreasing {
                    at: rows[i],
                    t: t[i],
                    previous: t[i - 1],
                });
            }
        }
        if t.len() < MIN_SAMPLES {
            return Err(DemoError::TooFewSamples {
                found: t.len(),
                needed: MIN_SAMPLES,
            });
        }
        Ok(Self { t, p })
    }

    /// Sample times, s, strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// Sample positions, m, base frame.
    pub fn positions(&self) -> &[Vec3] {
        &self.p
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Always false: a valid demonstration has at least [`MIN_SAMPLES`] samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Duration `t_last - t_first`, s: the `tau_s` of a DMP learned from it.
    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1] - self.t[0]
    }

    /// The demonstration as CSV text with the header `t,x,y,z`.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("t,x,y,z\n");
        for (t, p) in self.t.iter().zip(&self.p) {
            out.push_str(&format!("{t},{},{},{}\n", p.x, p.y, p.z));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(rows: usize) -> String {
        let mut s = String::from("t,x,y,z\n");
        for i in 0..rows {
            s.push_str(&format!(
                "{},{},0.1,0.2\n",
                i as f64 * 0.01,
                i as f64 * 0.001
            ));
        }
        s
    }

    #[test]
    fn parses_and_round_trips() {
        let d = Demonstration::from_csv(&csv(40)).unwrap();
        assert_eq!(d.len(), 40);
        assert!((d.duration() - 0.39).abs() < 1e-12);
        assert_eq!(Demonstration::from_csv(&d.to_csv()).unwrap(), d);
    }

    #[test]
    fn accepts_columns_in_any_order() {
        let mut s = String::from("z, t ,y,x\n");
        for i in 0..40 {
            s.push_str(&format!("3,{},2,1\n", i));
        }
        let d = Demonstration::from_csv(&s).unwrap();
        assert_eq!(d.positions()[5], Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(d.times()[5], 5.0);
    }

    #[test]
    fn errors_name_line_and_column() {
        let cases: Vec<(String, &str)> = vec![
            (String::new(), "empty"),
            ("t,x,y\n".into(), "no column `z`"),
            ("t,x,y,z,w\n".into(), "column 5: unexpected column `w`"),
            ("t,x,x,z\n".into(), "column 3: unexpected column `x`"),
            (
                csv(40).replace("0.05,0.005", "0.05,abc"),
                "line 7, column x: `abc` is not a number",
            ),
            (
                csv(40).replace("0.05,0.005", "0.05,NaN"),
                "line 7, column x: value is NaN",
            ),
            (
                csv(40).replace("0.05,0.005", "0.05,inf"),
                "line 7, column x: value is NaN",
            ),
            (
                csv(40).replace("0.05,0.005,0.1,0.2", "0.05,0.005,0.1"),
                "line 7: 3 cells",
            ),
            (
                csv(40).replace("0.05,", "0.04,"),
                "line 7: time 0.04 s is not after",
            ),
            (
                csv(40).replace("0.05,", "0.01,"),
                "line 7: time 0.01 s is not after",
            ),
            (csv(10), "10 samples, at least 30 needed"),
        ];
        for (text, expected) in cases {
            let err = Demonstration::from_csv(&text).unwrap_err().to_string();
            assert!(
                err.contains(expected),
                "{err:?} does not contain {expected:?}"
            );
        }
    }

    #[test]
    fn zero_duration_is_its_own_error() {
        let mut s = String::from("t,x,y,z\n");
        for _ in 0..40 {
            s.push_str("1,0,0,0\n");
        }
        assert_eq!(Demonstration::from_csv(&s), Err(DemoError::ZeroDuration));
    }

    #[test]
    fn array_errors_name_the_sample() {
        let t: Vec<f64> = (0..40).map(f64::from).collect();
        let mut p = vec![[0.0; 3]; 40];
        p[12][2] = f64::NAN;
        let err = Demonstration::new(t.clone(), p).unwrap_err();
        assert_eq!(
            err.to_string(),
            "sample 12, column z: value is NaN or infinite"
        );
        assert!(matches!(
            Demonstration::new(t, vec![[0.0; 3]; 3]),
            Err(DemoError::LengthMismatch { .. })
        ));
    }
}
