//! A flat obstacle the arm can press on: a stiff, damped face that pushes back along its
//! normal on whatever passes it, and never pulls.

use nalgebra::Vector3;

/// A wall's text that [`Wall::parse`] refused: the text and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("wall `{text}`: {problem}")]
pub struct WallError {
    /// The text given.
    pub text: String,
    /// What is wrong with it.
    pub problem: WallProblem,
}

/// What is wrong with a wall's text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WallProblem {
    /// Not a direction, an axis, `=` and a number.
    #[error("{WALL_FORM}")]
    Form,
    /// An axis other than x, y or z.
    #[error("axis `{0}`: {WALL_FORM}")]
    Axis(String),
    /// The position is not a number.
    #[error("position `{position}`: {why}")]
    Position {
        /// The text after `=`.
        position: String,
        /// Why it is not a number.
        why: String,
    },
    /// The position is beyond the arm's reach, m.
    #[error("position {0} m is outside the arm's reach [-2, 2]")]
    Reach(f64),
}

const WALL_FORM: &str = "expected a direction and an axis, `=` and a position in m, e.g. `+x=0.55`";

/// A flat wall: its face is the plane `normal . p = offset`; a point with `normal . p <
/// offset` is inside it by the difference, and the wall pushes it out along `normal` with
/// `stiffness * depth - damping * (normal . v)`, never a pull.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Unit normal, pointing from the wall into free space.
    pub normal: Vector3<f64>,
    /// `normal . p` on the face. Unit: m.
    pub offset: f64,
    /// Contact stiffness. Unit: N/m.
    pub stiffness: f64,
    /// Contact damping. Unit: N s/m.
    pub damping: f64,
}

impl Wall {
    /// Default contact stiffness, N/m: a rigid obstacle such as a table edge behind a few
    /// millimetres of give (the tool, the skin), ten times the idle hold's 2010 N/m.
    pub const STIFFNESS: f64 = 20_000.0;
    /// Default contact damping, N s/m.
    pub const DAMPING: f64 = 200.0;

    /// A wall across `axis` (0 x, 1 y, 2 z) at `position` (m, base frame) that stops motion
    /// towards `+axis` (`positive`) or `-axis` past it, with the default contact.
    pub fn across(axis: usize, position: f64, positive: bool) -> Self {
        let mut normal = Vector3::zeros();
        normal[axis] = if positive { -1.0 } else { 1.0 };
        Self {
            normal,
            offset: normal[axis] * position,
            stiffness: Self::STIFFNESS,
            damping: Self::DAMPING,
        }
    }

    /// Parses `+x=0.55` (a wall at x = 0.55 m stopping motion towards +x), `-z=0.3` and the
    /// like; the error names what is wrong.
    pub fn parse(text: &str) -> Result<Self, WallError> {
        let error = |problem| WallError {
            text: text.to_string(),
            problem,
        };
        let (side, position) = text
            .split_once('=')
            .ok_or_else(|| error(WallProblem::Form))?;
        let positive = match side.chars().next() {
            Some('+') => true,
            Some('-') => false,
            _ => return Err(error(WallProblem::Form)),
        };
        let axis = match &side[1..] {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            other => return Err(error(WallProblem::Axis(other.to_string()))),
        };
        let parsed: f64 = position
            .trim()
            .parse()
            .map_err(|e: std::num::ParseFloatError| {
                error(WallProblem::Position {
                    position: position.to_string(),
                    why: e.to_string(),
                })
            })?;
        if !parsed.is_finite() || parsed.abs() > 2.0 {
            return Err(error(WallProblem::Reach(parsed)));
        }
        Ok(Self::across(axis, parsed, positive))
    }

    /// How far `p` is inside the wall, m (0 outside).
    pub fn depth(&self, p: &Vector3<f64>) -> f64 {
        (self.offset - self.normal.dot(p)).max(0.0)
    }

    /// The force the wall exerts on a point at `p` moving at `v`. Unit: N, base frame.
    pub fn force(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let depth = self.depth(p);
        if depth == 0.0 {
            return Vector3::zeros();
        }
        let push = self.stiffness * depth - self.damping * self.normal.dot(v);
        self.normal * push.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_pushes_out_what_passes_it_and_never_pulls() {
        let w = Wall::parse("+x=0.5").unwrap();
        assert_eq!(
            w.force(&Vector3::new(0.49, 0.0, 0.0), &Vector3::zeros()),
            Vector3::zeros()
        );
        // 2 mm in, at rest: 40 N back along -x.
        let f = w.force(&Vector3::new(0.502, 0.3, 0.1), &Vector3::zeros());
        assert!((f - Vector3::new(-40.0, 0.0, 0.0)).norm() < 1e-9, "{f}");
        // Leaving fast: the damping would pull; the wall does not.
        let f = w.force(
            &Vector3::new(0.5001, 0.0, 0.0),
            &Vector3::new(-1.0, 0.0, 0.0),
        );
        assert_eq!(f, Vector3::zeros());
        let below = Wall::parse("-z=0.3").unwrap();
        let f = below.force(&Vector3::new(0.0, 0.0, 0.299), &Vector3::zeros());
        assert!((f - Vector3::new(0.0, 0.0, 20.0)).norm() < 1e-9, "{f}");
    }

    #[test]
    fn a_malformed_wall_names_what_is_wrong() {
        for (text, says) in [
            ("x=0.5", "expected a direction"),
            ("+w=0.5", "axis `w`"),
            ("+x", "expected a direction"),
            ("+x=far", "position `far`"),
            ("+x=9", "outside the arm's reach"),
        ] {
            let e = Wall::parse(text).unwrap_err().to_string();
            assert!(e.contains(says), "{text}: {e}");
        }
    }
}
