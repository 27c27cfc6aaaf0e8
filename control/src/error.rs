//! The typed error every law returns from construction when a parameter is out of range.

use std::fmt;

/// A parameter that failed validation: which one, what it was, and what is allowed.
///
/// `field` is the dotted path used in configuration files and the REST API
/// (for example `stiffness.k_max`), so the message points at the key to fix.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Dotted path of the offending parameter, e.g. `timing.a_tau`.
    pub field: &'static str,
    /// The rejected value.
    pub value: f64,
    /// Human-readable description of the allowed range, e.g. `(0, inf)`.
    pub allowed: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} = {} is outside the allowed range {}",
            self.field, self.value, self.allowed
        )
    }
}

impl std::error::Error for ParamError {}

/// Bounds of an allowed range; `None` means unbounded on that side.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Range {
    lo: Option<(f64, bool)>,
    hi: Option<(f64, bool)>,
}

impl Range {
    /// `(0, inf)`
    pub(crate) const POSITIVE: Range = Range {
        lo: Some((0.0, false)),
        hi: None,
    };

    /// `[lo, hi]`
    pub(crate) const fn closed(lo: f64, hi: f64) -> Range {
        Range {
            lo: Some((lo, true)),
            hi: Some((hi, true)),
        }
    }

    /// `(lo, hi]`
    pub(crate) const fn open_closed(lo: f64, hi: f64) -> Range {
        Range {
            lo: Some((lo, false)),
            hi: Some((hi, true)),
        }
    }

    /// `(lo, hi)`
    pub(crate) const fn open(lo: f64, hi: f64) -> Range {
        Range {
            lo: Some((lo, false)),
            hi: Some((hi, false)),
        }
    }

    fn contains(&self, v: f64) -> bool {
        if !v.is_finite() {
            return false;
        }
        let lo_ok = match self.lo {
            None => true,
            Some((lo, true)) => v >= lo,
            Some((lo, false)) => v > lo,
        };
        let hi_ok = match self.hi {
            None => true,
            Some((hi, true)) => v <= hi,
            Some((hi, false)) => v < hi,
        };
        lo_ok && hi_ok
    }

    fn describe(&self) -> String {
        let lo = match self.lo {
            None => "(-inf".to_string(),
            Some((lo, true)) => format!("[{lo}"),
            Some((lo, false)) => format!("({lo}"),
        };
        let hi = match self.hi {
            None => "inf)".to_string(),
            Some((hi, true)) => format!("{hi}]"),
            Some((hi, false)) => format!("{hi})"),
        };
        format!("{lo}, {hi}")
    }
}

/// Checks that `value` is finite and inside `range`, naming `field` otherwise.
pub(crate) fn check(field: &'static str, value: f64, range: Range) -> Result<(), ParamError> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            allowed: range.describe(),
        })
    }
}

/// Checks an ordering constraint between two parameters (`lower < upper`).
pub(crate) fn check_less(
    field: &'static str,
    value: f64,
    upper_name: &'static str,
    upper: f64,
) -> Result<(), ParamError> {
    if value < upper {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            allowed: format!("below {upper_name} = {upper}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_field_and_range() {
        let err = check("stiffness.k_max", -1.0, Range::POSITIVE).unwrap_err();
        assert_eq!(err.field, "stiffness.k_max");
        assert_eq!(
            err.to_string(),
            "stiffness.k_max = -1 is outside the allowed range (0, inf)"
        );
    }

    #[test]
    fn rejects_non_finite_even_when_unbounded() {
        assert!(check("a", f64::NAN, Range::POSITIVE).is_err());
        assert!(check("a", f64::INFINITY, Range::POSITIVE).is_err());
        assert!(check("a", 0.0, Range::POSITIVE).is_err());
        assert!(check("a", 1.0, Range::open_closed(0.0, 1.0)).is_ok());
        assert!(check("a", 1.0, Range::open(0.0, 1.0)).is_err());
        assert!(check("a", 0.0, Range::closed(0.0, 1.0)).is_ok());
    }
}
