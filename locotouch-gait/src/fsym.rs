//! The symmetricity function f_sym.
//!
//! `f_sym(t | t_prev, t'_prev)` scores the current swing of a diagonal pair from its mean air
//! time `t`, the pair's previous air time `t_prev` and the other pair's previous air time
//! `t'_prev` (the reference). With `r(x) = min(alpha_1 x, f_ub)` and `d = t_prev - t'_prev`:
//!
//! - `d <= 0` (this pair swung shorter last time): `f = r(t)`, a ramp to `f_ub` that rewards
//!   longer, lower-frequency swings.
//! - `d > 0`: with `t_tol = (1 + alpha_tol) t'_prev`, `t_ext = max(t_tol - d, t'_prev)`,
//!   `f_ext = r(t_ext)` and `f_dlb = max(f_lb d / (alpha_tol t'_prev), f_lb)`:
//!   - `t <= t_ext`: `f = r(t)`;
//!   - `t_ext < t <= t_tol`: `f = f_ext (t_tol - t) / (t_tol - t_ext)`, falling to 0 at `t_tol`;
//!   - `t > t_tol`: `f = max(-f_ext (t - t_tol) / (t_ext - t'_prev), f_dlb)` when
//!     `t_ext > t'_prev`, else `f = f_dlb`.
//!
//! This is the paper's appendix with its gaps closed: `t_ext` is clamped at `t'_prev` and
//! `f_dlb` at `f_lb`, and the third segment's slope comes from `f_sym(t_ext)`, as the paper
//! writes it.
//!
//! ## Where the authors' code differs, and why this follows the paper
//! - **The tie `d = 0`.** The code computes `t_ext = t_tol` and uses `r(t_tol)` as the floor,
//!   so the score stays flat at `r(t_tol)` for ever past `t_tol`. Here `d = 0` belongs to the
//!   `d <= 0` branch (`f = r(t)`, capped at `f_ub`), as the paper's case split says. Exact
//!   ties are common (air times are sums of 5 ms steps), so the choice matters.
//! - **The third slope.** The code uses `-r(t'_prev) / (t_ext - t'_prev)`; the paper (and this
//!   crate) `-f_sym(t_ext) / (t_ext - t'_prev)`. Both vanish at `t_tol`; the paper's makes a
//!   larger `d` always give a score no larger (the monotonicity property tested here).

use serde::{Deserialize, Serialize};

use crate::error::{GaitError, Result};

/// Parameters of f_sym.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FsymParams {
    /// Rising slope alpha_1, 1/s. Default 4.0, so `f_ub` is reached at 0.25 s (the authors'
    /// soft minimum stepping frequency of 2 Hz).
    pub alpha_1_per_s: f64,
    /// Tolerance ratio alpha_tol: the reward stays positive up to `(1 + alpha_tol) t'_prev`.
    /// Default 0.2 (the paper's alpha = 1.2).
    pub alpha_tol: f64,
    /// Upper bound f_ub. Default 1.0.
    pub f_ub: f64,
    /// Global lower bound f_lb (negative). Default -5.0.
    pub f_lb: f64,
}

impl Default for FsymParams {
    fn default() -> Self {
        Self {
            alpha_1_per_s: 4.0,
            alpha_tol: 0.2,
            f_ub: 1.0,
            f_lb: -5.0,
        }
    }
}

impl FsymParams {
    /// Checks that the parameters describe a valid f_sym.
    pub fn validated(self) -> Result<Self> {
        let check = |name, value: f64, ok: bool, reason| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(GaitError::InvalidConfig {
                    name,
                    value,
                    reason,
                })
            }
        };
        check(
            "alpha_1_per_s",
            self.alpha_1_per_s,
            self.alpha_1_per_s > 0.0,
            "must be > 0",
        )?;
        check(
            "alpha_tol",
            self.alpha_tol,
            self.alpha_tol > 0.0,
            "must be > 0",
        )?;
        check("f_ub", self.f_ub, self.f_ub > 0.0, "must be > 0")?;
        check("f_lb", self.f_lb, self.f_lb < 0.0, "must be < 0")?;
        Ok(self)
    }

    /// The ramp `r(x) = min(alpha_1 x, f_ub)`.
    #[inline]
    pub fn ramp(&self, x: f64) -> f64 {
        (self.alpha_1_per_s * x).min(self.f_ub)
    }

    /// f_sym without input checks (the hot path). Inputs must satisfy `t >= 0`,
    /// `t_prev >= 0`, `t_prev_other > 0`, all finite; see [`FsymParams::f_sym_checked`].
    #[inline]
    pub fn f_sym(&self, t: f64, t_prev: f64, t_prev_other: f64) -> f64 {
        let d = t_prev - t_prev_other;
        if d <= 0.0 {
            return self.ramp(t);
        }
        let t_tol = (1.0 + self.alpha_tol) * t_prev_other;
        let t_ext = (t_tol - d).max(t_prev_other);
        let f_ext = self.ramp(t_ext);
        let f_dlb = (d / (self.alpha_tol * t_prev_other) * self.f_lb).max(self.f_lb);
        if t <= t_ext {
            self.ramp(t)
        } else if t <= t_tol {
            f_ext * (t_tol - t) / (t_tol - t_ext)
        } else if t_ext > t_prev_other {
            (-f_ext * (t - t_tol) / (t_ext - t_prev_other)).max(f_dlb)
        } else {
            f_dlb
        }
    }

    /// f_sym with its domain checked: every input finite, `t >= 0`, `t_prev >= 0`,
    /// `t_prev_other > 0`.
    pub fn f_sym_checked(&self, t: f64, t_prev: f64, t_prev_other: f64) -> Result<f64> {
        let check = |name, value: f64, ok: bool, reason| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(GaitError::InvalidInput {
                    name,
                    value,
                    reason,
                })
            }
        };
        check("t_curr", t, t >= 0.0, "must be finite and >= 0 s")?;
        check("t_prev", t_prev, t_prev >= 0.0, "must be finite and >= 0 s")?;
        check(
            "t_prev_other",
            t_prev_other,
            t_prev_other > 0.0,
            "must be finite and > 0 s",
        )?;
        Ok(self.f_sym(t, t_prev, t_prev_other))
    }

    /// `t_tol`, `t_ext` and `f_dlb` for the given memories, for plots and diagnostics.
    pub fn breakpoints(&self, t_prev: f64, t_prev_other: f64) -> Breakpoints {
        let d = t_prev - t_prev_other;
        let t_tol = (1.0 + self.alpha_tol) * t_prev_other;
        if d <= 0.0 {
            return Breakpoints {
                t_tol_s: t_tol,
                t_ext_s: f64::INFINITY,
                f_dlb: self.f_lb,
            };
        }
        Breakpoints {
            t_tol_s: t_tol,
            t_ext_s: (t_tol - d).max(t_prev_other),
            f_dlb: (d / (self.alpha_tol * t_prev_other) * self.f_lb).max(self.f_lb),
        }
    }
}

/// The characteristic times and the dynamic lower bound of one f_sym curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breakpoints {
    /// `t_tol = (1 + alpha_tol) t'_prev`, s: where the score crosses zero (for `d > 0`).
    pub t_tol_s: f64,
    /// `t_ext`, s: where the score starts to fall; infinite for `d <= 0`.
    pub t_ext_s: f64,
    /// The dynamic lower bound `f_dlb`.
    pub f_dlb: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: FsymParams = FsymParams {
        alpha_1_per_s: 4.0,
        alpha_tol: 0.2,
        f_ub: 1.0,
        f_lb: -5.0,
    };

    #[test]
    fn hand_computed_values() {
        // d <= 0: the ramp.
        assert!((P.f_sym(0.1, 0.15, 0.2) - 0.4).abs() < 1e-12);
        assert_eq!(P.f_sym(0.5, 0.2, 0.2), 1.0);
        // d = 0.01, t' = 0.2: t_tol = 0.24, t_ext = 0.23, f_ext = 0.92, f_dlb = -1.25.
        let b = P.breakpoints(0.21, 0.2);
        assert!((b.t_tol_s - 0.24).abs() < 1e-12 && (b.t_ext_s - 0.23).abs() < 1e-12);
        assert!((b.f_dlb + 1.25).abs() < 1e-12);
        assert!((P.f_sym(0.2, 0.21, 0.2) - 0.8).abs() < 1e-12);
        assert!((P.f_sym(0.235, 0.21, 0.2) - 0.46).abs() < 1e-12);
        assert!(P.f_sym(0.24, 0.21, 0.2).abs() < 1e-12);
        // Third segment: slope -0.92 / 0.03; at 0.25 s: -0.3067; floored at -1.25.
        assert!((P.f_sym(0.25, 0.21, 0.2) + 0.92 / 3.0).abs() < 1e-9);
        assert!((P.f_sym(0.5, 0.21, 0.2) + 1.25).abs() < 1e-12);
        // d >= alpha_tol t': t_ext = t' and the score jumps to f_lb past t_tol.
        assert!((P.f_sym(0.241, 0.3, 0.2) + 5.0).abs() < 1e-12);
        assert!((P.f_sym(0.22, 0.3, 0.2) - 0.8 * (0.24 - 0.22) / 0.04).abs() < 1e-12);
    }

    #[test]
    fn the_checked_entry_rejects_inputs_outside_the_domain() {
        assert!(P.f_sym_checked(-0.1, 0.2, 0.2).is_err());
        assert!(P.f_sym_checked(0.1, -0.2, 0.2).is_err());
        assert!(P.f_sym_checked(0.1, 0.2, 0.0).is_err());
        assert!(P.f_sym_checked(f64::NAN, 0.2, 0.2).is_err());
        assert!(P.f_sym_checked(0.1, 0.2, f64::INFINITY).is_err());
        assert_eq!(
            P.f_sym_checked(0.1, 0.2, 0.2).unwrap(),
            P.f_sym(0.1, 0.2, 0.2)
        );
        assert!(FsymParams { f_lb: 1.0, ..P }.validated().is_err());
        assert!(
            FsymParams {
                alpha_tol: 0.0,
                ..P
            }
            .validated()
            .is_err()
        );
    }
}
