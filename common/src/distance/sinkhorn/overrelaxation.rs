//! Adaptive over-relaxation of the Sinkhorn scaling updates: the same fixed point in
//! fewer iterations, the factor decided only from the measured marginal errors.

use super::*;

/// The over-relaxed scaling update: `plain` itself for `w = 1` (bit for bit), else
/// `old * (plain / old)^w`, which near the fixed point (`plain / old` within
/// [`LINEAR_RELAX`] of 1) is replaced by its first-order form `old * (1 + w (t - 1))`
/// (the same local convergence, without a `pow` per entry).
#[inline(always)]
pub(super) fn relax(old: f64, plain: f64, w: f64) -> f64 {
    if w == 1.0 {
        return plain;
    }
    let t = plain / old;
    let r = t - 1.0;
    if r.abs() <= LINEAR_RELAX {
        // Not `mul_add`: outside the SIMD kernels that would be a libm call.
        old * (1.0 + w * r)
    } else {
        old * t.powf(w)
    }
}

/// How close to 1 the ratio of [`relax`] must be for its first-order form.
pub(super) const LINEAR_RELAX: f64 = 0.25;

/// The adaptive over-relaxation factor `w` of the scaling updates, decided only
/// from the marginal errors measured at the checks (so deterministic).
///
/// Plain Sinkhorn (`w = 1`) converges linearly at some rate `theta` per iteration;
/// successive over-relaxation with `w <= w* = 2 / (1 + sqrt(1 - theta))` then
/// converges at the largest root `rho` of `(rho + w - 1)^2 = rho w^2 theta`, and `w*`
/// is the fastest. Whenever the error has decayed at a steady rate over two check
/// intervals (their per-iteration rates agree to half of `1 - rate`), `theta` is
/// estimated from that rate and the current `w` (inverting the relation above), and
/// `w` is raised to the `w*` of the estimate (at most [`MAX_OMEGA`]). If the error
/// grows between two checks, `w` falls halfway back to 1 and is not raised again.
#[derive(Debug, Clone)]
pub(super) struct Overrelaxation {
    enabled: bool,
    raise: bool,
    omega: f64,
    errors: [f64; 2],
    seen: usize,
}

/// Upper bound of the over-relaxation factor (the iteration diverges at 2).
pub(super) const MAX_OMEGA: f64 = 1.95;

impl Overrelaxation {
    pub(super) fn new(enabled: bool) -> Self {
        Self {
            enabled,
            raise: enabled,
            omega: 1.0,
            errors: [f64::NAN; 2],
            seen: 0,
        }
    }

    pub(super) fn factor(&self) -> f64 {
        self.omega
    }

    /// Takes the marginal error measured at a check.
    pub(super) fn observe(&mut self, err: f64) {
        if !self.enabled || !err.is_finite() {
            return;
        }
        let [e2, e1] = self.errors;
        self.errors = [e1, err];
        self.seen += 1;
        if self.seen < 3 {
            return;
        }
        if self.omega > 1.0 && err > e1 {
            self.omega = 1.0 + 0.5 * (self.omega - 1.0);
            self.raise = false;
            self.seen = 1;
            return;
        }
        if !self.raise {
            return;
        }
        let per = 1.0 / CHECK_EVERY as f64;
        let (r0, r1) = ((e1 / e2).powf(per), (err / e1).powf(per));
        if !(r1 < 1.0 && r1 > 0.0 && (r1 - r0).abs() < 0.5 * (1.0 - r1)) {
            return;
        }
        let w = self.omega;
        let theta = ((r1 + w - 1.0).powi(2) / (r1 * w * w)).min(1.0);
        let best = (2.0 / (1.0 + (1.0 - theta).sqrt())).min(MAX_OMEGA);
        if best > w {
            self.omega = best;
            // Rates measured across the change are not steady ones.
            self.seen = 1;
        }
    }
}
