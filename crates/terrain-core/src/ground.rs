//! Ground signature: mean `A_g` and standard deviation `s_g` of a ground window (thesis Eq. 2-3),
//! and [`IntensitySet`], the per-pixel tests derived from it once per frame.

use crate::error::{Error, Result};
use crate::frame::GrayView;
use crate::simd::{Dispatch, Kernels};

/// The ground signature of a frame (thesis Eq. 2 and 3).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundSignature {
    /// `A_g`: mean grey level of the ground window.
    pub mean: f64,
    /// `s_g`: population standard deviation of the ground window.
    pub std: f64,
    /// Number of pixels in the window.
    pub count: u64,
}

impl GroundSignature {
    /// Errors unless `mean` is in `[0, 255]` and `std` is finite and non-negative (a signature
    /// built by hand or deserialised may not be).
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=255.0).contains(&self.mean) {
            return Err(Error::param(
                "A_g",
                self.mean,
                "the ground mean must be a grey level in [0, 255]",
            ));
        }
        if !(self.std.is_finite() && self.std >= 0.0) {
            return Err(Error::param(
                "s_g",
                self.std,
                "the ground standard deviation must be finite and >= 0",
            ));
        }
        Ok(())
    }
}

/// Which rows form the ground window (always the full width, as in the thesis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GroundWindow {
    /// The bottom `height / divisor` rows (integer division), at least one row.
    /// `divisor = 6` is the thesis's 40 of 240 rows.
    BottomPart {
        /// The frame height is divided by this (>= 1).
        divisor: usize,
    },
    /// Exactly this many bottom rows (>= 1, at most the frame height).
    BottomRows(usize),
}

/// Parameters of the ground signature (thesis Eq. 2-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GroundParams {
    /// The ground window: by default the bottom sixth of the rows (the thesis used the bottom
    /// 40 of 240 rows).
    pub window: GroundWindow,
}

impl Default for GroundParams {
    fn default() -> Self {
        GroundParams {
            window: GroundWindow::BottomPart { divisor: 6 },
        }
    }
}

impl GroundParams {
    /// Errors when the divisor or row count is zero.
    pub fn validate(&self) -> Result<()> {
        match self.window {
            GroundWindow::BottomPart { divisor: 0 } => {
                Err(Error::param("ground divisor", 0, "must be at least 1"))
            }
            GroundWindow::BottomRows(0) => {
                Err(Error::param("ground rows", 0, "must be at least 1"))
            }
            _ => Ok(()),
        }
    }

    /// The number of bottom rows in the window of a frame `height` rows high.
    ///
    /// Errors when the parameters are invalid or an explicit row count exceeds `height`.
    pub fn rows_for(&self, height: usize) -> Result<usize> {
        self.validate()?;
        match self.window {
            GroundWindow::BottomPart { divisor } => Ok((height / divisor).max(1).min(height)),
            GroundWindow::BottomRows(n) if n <= height => Ok(n),
            GroundWindow::BottomRows(n) => Err(Error::param(
                "ground rows",
                n,
                "must not exceed the frame height",
            )),
        }
    }
}

/// The ground signature of `view` over the window of `params` (thesis Eq. 2-3).
///
/// Exact: the sum and the sum of squares are integers (u64 / u128), the mean is
/// `sum / n` and the population variance `(n * sum_sq - sum^2) / n^2`, each with a single
/// floating-point division of exact integers. The thesis's Java divided integers inside the
/// mean (truncating `A_g`) and divided by `width * 39` for a 40-row window; neither is kept.
///
/// ```
/// use terrain_core::frame::GrayView;
/// use terrain_core::ground::{GroundParams, GroundWindow, ground_signature};
/// let data = [0, 0, 10, 30];
/// let view = GrayView::packed(&data, 2, 2)?;
/// let params = GroundParams { window: GroundWindow::BottomRows(1) };
/// let sig = ground_signature(view, &params)?;
/// assert_eq!((sig.mean, sig.std, sig.count), (20.0, 10.0, 2));
/// # Ok::<(), terrain_core::Error>(())
/// ```
pub fn ground_signature(view: GrayView<'_>, params: &GroundParams) -> Result<GroundSignature> {
    ground_signature_with(view, params, Kernels::auto())
}

/// [`ground_signature`] with the row kernels of `dispatch` (see [`crate::simd`]); every level
/// gives the same result. Errors as [`ground_signature`] does, and when the CPU cannot run
/// `dispatch`.
pub fn ground_signature_dispatch(
    view: GrayView<'_>,
    params: &GroundParams,
    dispatch: Dispatch,
) -> Result<GroundSignature> {
    ground_signature_with(view, params, Kernels::new(dispatch)?)
}

pub(crate) fn ground_signature_with(
    view: GrayView<'_>,
    params: &GroundParams,
    kernels: Kernels,
) -> Result<GroundSignature> {
    let rows = params.rows_for(view.height())?;
    let mut sum = 0u64;
    let mut sum_sq = 0u64;
    for row in view.rows().skip(view.height() - rows) {
        let (s, q) = kernels.sums(row);
        sum += s;
        sum_sq += q;
    }
    let n = (rows * view.width()) as u64;
    Ok(signature_from_sums(n, sum, sum_sq))
}

/// The signature of `n > 0` pixels with the given sum and sum of squares.
pub(crate) fn signature_from_sums(n: u64, sum: u64, sum_sq: u64) -> GroundSignature {
    let nn = n as u128;
    let var_num = nn * sum_sq as u128 - (sum as u128) * (sum as u128);
    let mean = sum as f64 / n as f64;
    let var = var_num as f64 / (nn * nn) as f64;
    GroundSignature {
        mean,
        std: var.sqrt(),
        count: n,
    }
}

/// A set of grey levels that is an interval or the complement of one, derived once per frame
/// from a floating-point comparison so that every fast path (and the reference) agrees with it
/// exactly. [`IntensitySet::count`] is branch-free and vectorises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct IntensitySet {
    lo: u8,
    span: u8,
    inside: bool,
}

impl IntensitySet {
    /// The empty set.
    pub const EMPTY: IntensitySet = IntensitySet {
        lo: 0,
        span: 255,
        inside: false,
    };

    /// Every grey level `p` with `pred(p)`, where `pred` holds on an interval (possibly empty)
    /// of `0..=255`, such as `a < p && p < b`, by scanning (the plain version of
    /// [`IntensitySet::between`], kept to test it against).
    #[cfg(test)]
    pub(crate) fn interval(pred: impl Fn(f64) -> bool) -> Self {
        let lo = (0..=255u8).find(|&p| pred(p as f64));
        let hi = (0..=255u8).rev().find(|&p| pred(p as f64));
        match (lo, hi) {
            (Some(lo), Some(hi)) if lo <= hi => IntensitySet {
                lo,
                span: hi - lo,
                inside: true,
            },
            _ => Self::EMPTY,
        }
    }

    /// The grey levels `p` with `above(p) && below(p)`, where `above` is monotone (false, then
    /// true from some level on) and `below` is monotone the other way (true, then false), such
    /// as `a < p` and `p < b`: the same set as the test helper `IntensitySet::interval` of the
    /// conjunction, found by two binary searches (16 evaluations instead of up to 512).
    pub(crate) fn between(above: impl Fn(f64) -> bool, below: impl Fn(f64) -> bool) -> Self {
        // The first level in 0..=256 where `above` holds (256: none).
        let (mut a, mut b) = (0u16, 256u16);
        while a < b {
            let m = (a + b) / 2;
            if above(m as f64) { b = m } else { a = m + 1 }
        }
        let first = a;
        // The first level in 0..=256 where `below` fails (0: none holds).
        let (mut a, mut b) = (0u16, 256u16);
        while a < b {
            let m = (a + b) / 2;
            if below(m as f64) { a = m + 1 } else { b = m }
        }
        let end = a;
        if first < end {
            IntensitySet {
                lo: first as u8,
                span: (end - 1 - first) as u8,
                inside: true,
            }
        } else {
            Self::EMPTY
        }
    }

    /// The grey levels `1..=255`.
    pub(crate) const fn nonzero() -> Self {
        IntensitySet {
            lo: 1,
            span: 254,
            inside: true,
        }
    }

    /// The grey levels not in `self`.
    pub fn complement(self) -> Self {
        IntensitySet {
            inside: !self.inside,
            ..self
        }
    }

    /// Whether grey level `p` is in the set.
    #[inline]
    pub fn contains(&self, p: u8) -> bool {
        (p.wrapping_sub(self.lo) <= self.span) == self.inside
    }

    /// The set as an inclusive interval `(lo, hi)` and whether it is that interval (`true`) or
    /// its complement (`false`).
    pub fn bounds(&self) -> ((u8, u8), bool) {
        ((self.lo, self.lo + self.span), self.inside)
    }

    /// How many pixels of `row` are in the set (with the SIMD kernel of
    /// [`crate::simd::default_dispatch`]).
    #[inline]
    pub fn count(&self, row: &[u8]) -> usize {
        Kernels::auto().count(row, self)
    }

    /// Writes `value` where a pixel of `row` is in the set and 0 elsewhere into `out` (which
    /// must be as long as `row`; extra bytes of either are ignored), and returns how many were.
    #[inline]
    pub fn mask_row(&self, row: &[u8], out: &mut [u8], value: u8) -> usize {
        let flip = (!self.inside) as u8;
        let mut n = 0usize;
        for (src, dst) in row.chunks(255).zip(out.chunks_mut(255)) {
            let mut c = 0u8;
            for (o, &p) in dst.iter_mut().zip(src) {
                let hit = (p.wrapping_sub(self.lo) <= self.span) as u8 ^ flip;
                *o = hit * value;
                c += hit;
            }
            n += c as usize;
        }
        n
    }

    /// `(lo, span, inside)`: the set is `{p : p - lo <= span (wrapping)}` when `inside`, its
    /// complement otherwise.
    #[inline]
    pub(crate) fn parts(&self) -> (u8, u8, bool) {
        (self.lo, self.span, self.inside)
    }

    /// A 256-entry table: `table()[p]` is `contains(p)`.
    pub fn table(&self) -> [bool; 256] {
        std::array::from_fn(|p| self.contains(p as u8))
    }
}

#[cfg(test)]
mod tests {
    use super::IntensitySet;

    /// `between` (binary searches) equals `interval` (scans) for every form the stages use,
    /// with bounds around, on and between the grey levels, and infinite ones.
    #[test]
    fn between_equals_interval() {
        let mut bounds = vec![f64::NEG_INFINITY, f64::INFINITY, -1e300, 1e300, -0.5, 255.5];
        for i in -4..=1040 {
            bounds.push(i as f64 / 4.0);
        }
        bounds.push(127.000_000_000_001);
        bounds.push(126.999_999_999_999);
        let mut seen_nonempty = 0;
        for (i, &lo) in bounds.iter().enumerate() {
            for &hi in bounds.iter().skip(i % 7).step_by(7) {
                let strict = IntensitySet::between(|p| lo < p, |p| p < hi);
                assert_eq!(
                    strict,
                    IntensitySet::interval(|p| lo < p && p < hi),
                    "{lo} {hi}"
                );
                let closed = IntensitySet::between(|p| lo <= p, |p| p <= hi);
                assert_eq!(
                    closed,
                    IntensitySet::interval(|p| lo <= p && p <= hi),
                    "{lo} {hi}"
                );
                seen_nonempty += (strict != IntensitySet::EMPTY) as usize;
            }
            let below = IntensitySet::between(|_| true, |p| p <= lo);
            assert_eq!(below, IntensitySet::interval(|p| p <= lo), "{lo}");
        }
        assert!(seen_nonempty > 1000);
    }
}
