//! `[calibration]`: how far the vehicle's predictions of consumed charge have been off on
//! flights that were held out of the fit — the empirical error distribution a calibrated
//! vehicle carries, and the prediction intervals read from it.
//!
//! The errors are relative, `e = (measured − predicted) / predicted`, one per held-out
//! flight, so a predicted charge `Q̂` and an error `e` give the charge `Q̂ · (1 + e)`. An
//! interval at confidence `P` is `Q̂ · (1 + q)` at the empirical quantiles `q` of the
//! errors ([`empirical_quantile`]). A vehicle without `[calibration]` has no interval:
//! [`crate::vehicle::Vehicle::calibration`] is `None` and nothing is invented.

use serde::{Deserialize, Serialize};
use sortie_energy::ParamError;

/// Fewest errors a `[calibration]` table may hold: below five, a 90 % interval would be
/// the sample's extremes with an expected coverage of at most 4/6.
pub const MIN_CALIBRATION_ERRORS: usize = 5;

/// `[calibration]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// How the held-out errors were made: `"leave-one-flight-out"` or `"k-fold:<k>"`.
    pub method: String,
    /// Number of flights the errors come from (at least the number of errors).
    pub flights: usize,
    /// Free text: which logs, which split, which command.
    #[serde(default)]
    pub source: String,
    /// Held-out relative errors of the pre-flight prediction's consumed charge, one per
    /// flight, `(measured − predicted) / predicted`.
    pub preflight_charge_error_rel: Vec<f64>,
    /// The same for the replay of the logged flight (optional).
    pub replay_charge_error_rel: Option<Vec<f64>>,
}

/// How the held-out errors of a [`Calibration`] were made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum CalibrationMethod {
    /// Each flight predicted by a fit to all the others.
    LeaveOneFlightOut,
    /// The flights split into `k` folds, each predicted by a fit to the other folds.
    KFold {
        /// Number of folds (≥ 2).
        k: usize,
    },
}

impl CalibrationMethod {
    /// Parses `"leave-one-flight-out"` or `"k-fold:<k>"` (k ≥ 2); the refusal names the
    /// key `calibration.method`.
    pub fn parse(s: &str) -> Result<Self, ParamError> {
        let bad = |msg: String| ParamError::new("calibration.method", msg);
        if s == "leave-one-flight-out" {
            return Ok(Self::LeaveOneFlightOut);
        }
        if let Some(k) = s.strip_prefix("k-fold:") {
            return match k.parse::<usize>() {
                Ok(k) if k >= 2 => Ok(Self::KFold { k }),
                _ => Err(bad(format!("k-fold needs an integer k ≥ 2, got {k:?}"))),
            };
        }
        Err(bad(format!(
            "expected \"leave-one-flight-out\" or \"k-fold:<k>\", got {s:?}"
        )))
    }
}

impl std::fmt::Display for CalibrationMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LeaveOneFlightOut => write!(f, "leave-one-flight-out"),
            Self::KFold { k } => write!(f, "k-fold:{k}"),
        }
    }
}

/// An interval of consumed charge read from the held-out errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChargeInterval {
    /// The prediction it is built around \[Ah\].
    pub predicted_ah: f64,
    /// Lower end \[Ah\] (`None` for a one-sided upper bound).
    pub lower_ah: Option<f64>,
    /// Upper end \[Ah\].
    pub upper_ah: f64,
    /// The confidence asked for, in (0, 1).
    pub confidence: f64,
    /// `true` when a quantile asked for lies beyond the sample's extremes, so the end is
    /// the smallest or largest error and the interval's coverage is below `confidence`
    /// (too few flights for this confidence).
    pub clamped: bool,
}

/// A validated `[calibration]`: the held-out errors, sorted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// How the errors were made.
    pub method: CalibrationMethod,
    /// Flights the errors come from.
    pub flights: usize,
    /// Free text from the file.
    pub source: String,
    /// Pre-flight relative charge errors, ascending.
    pub preflight_charge_error_rel: Vec<f64>,
    /// Replay relative charge errors, ascending (if the file gave them).
    pub replay_charge_error_rel: Option<Vec<f64>>,
}

/// Which of a [`Calibration`]'s error sets an interval is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorSet {
    /// The pre-flight prediction from the route alone.
    Preflight,
    /// The replay of a logged flight.
    Replay,
}

impl Calibration {
    /// Validates `c`: a known method, every error finite and > −1 (a measured charge
    /// above zero), at least [`MIN_CALIBRATION_ERRORS`] errors per list, and `flights` at
    /// least the number of errors. Refusals name the key
    /// (`calibration.preflight_charge_error_rel[3]`).
    pub fn from_config(c: &CalibrationConfig) -> Result<Self, ParamError> {
        let method = CalibrationMethod::parse(&c.method)?;
        let check = |name: &str, v: &[f64]| -> Result<Vec<f64>, ParamError> {
            let key = format!("calibration.{name}");
            if v.len() < MIN_CALIBRATION_ERRORS {
                return Err(ParamError::new(
                    key,
                    format!(
                        "needs at least {MIN_CALIBRATION_ERRORS} held-out errors, got {}",
                        v.len()
                    ),
                ));
            }
            if let Some((i, x)) = v
                .iter()
                .enumerate()
                .find(|(_, x)| !(x.is_finite() && **x > -1.0))
            {
                return Err(ParamError::new(
                    format!("{key}[{i}]"),
                    format!(
                        "must be a finite relative error > -1 ((measured − predicted) / predicted), got {x}"
                    ),
                ));
            }
            if v.len() > c.flights {
                return Err(ParamError::new(
                    "calibration.flights",
                    format!(
                        "is {} but {key} holds {} errors (one per flight)",
                        c.flights,
                        v.len()
                    ),
                ));
            }
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            Ok(s)
        };
        let preflight = check("preflight_charge_error_rel", &c.preflight_charge_error_rel)?;
        let replay = match &c.replay_charge_error_rel {
            None => None,
            Some(v) => Some(check("replay_charge_error_rel", v)?),
        };
        Ok(Self {
            method,
            flights: c.flights,
            source: c.source.clone(),
            preflight_charge_error_rel: preflight,
            replay_charge_error_rel: replay,
        })
    }

    /// The sorted errors of `set` (`None`: the file gave no replay errors).
    pub fn errors(&self, set: ErrorSet) -> Option<&[f64]> {
        match set {
            ErrorSet::Preflight => Some(&self.preflight_charge_error_rel),
            ErrorSet::Replay => self.replay_charge_error_rel.as_deref(),
        }
    }

    /// The two-sided interval of the charge for a pre-flight prediction `predicted_ah`
    /// at `confidence` P: `Q̂ · (1 + q((1 − P)/2))` to `Q̂ · (1 + q((1 + P)/2))`, the
    /// quantiles by [`empirical_quantile`]. `None` if P is not in (0, 1) or
    /// `predicted_ah` is not finite and ≥ 0.
    pub fn preflight_interval(&self, predicted_ah: f64, confidence: f64) -> Option<ChargeInterval> {
        interval(
            &self.preflight_charge_error_rel,
            predicted_ah,
            confidence,
            true,
        )
    }

    /// The one-sided upper bound of the charge for a pre-flight prediction at
    /// `confidence` P: `Q̂ · (1 + q(P))` (the charge stays below it with probability P).
    pub fn preflight_upper(&self, predicted_ah: f64, confidence: f64) -> Option<ChargeInterval> {
        interval(
            &self.preflight_charge_error_rel,
            predicted_ah,
            confidence,
            false,
        )
    }
}

/// The interval of `predicted_ah` at `confidence` from the ascending `errors`: two-sided
/// or the one-sided upper bound. `None` on a confidence outside (0, 1), a prediction
/// that is not finite and ≥ 0, or no errors.
pub fn interval(
    errors: &[f64],
    predicted_ah: f64,
    confidence: f64,
    two_sided: bool,
) -> Option<ChargeInterval> {
    let valid =
        confidence > 0.0 && confidence < 1.0 && predicted_ah.is_finite() && predicted_ah >= 0.0;
    if !valid {
        return None;
    }
    let (hi_p, lo_p) = if two_sided {
        ((1.0 + confidence) / 2.0, Some((1.0 - confidence) / 2.0))
    } else {
        (confidence, None)
    };
    let (hi, hi_clamped) = empirical_quantile(errors, hi_p)?;
    let (lower_ah, lo_clamped) = match lo_p {
        Some(p) => {
            let (lo, c) = empirical_quantile(errors, p)?;
            (Some(predicted_ah * (1.0 + lo)), c)
        }
        None => (None, false),
    };
    Some(ChargeInterval {
        predicted_ah,
        lower_ah,
        upper_ah: predicted_ah * (1.0 + hi),
        confidence,
        clamped: hi_clamped || lo_clamped,
    })
}

/// The empirical `p`-quantile of the ascending `sorted` values, Hyndman & Fan (1996)
/// definition 6 (the Weibull plotting position, Minitab's and SPSS's default): with n
/// values x₍₁₎ ≤ … ≤ x₍ₙ₎ and h = (n + 1)·p, the quantile is x₍⌊h⌋₎ + (h − ⌊h⌋)·
/// (x₍⌊h⌋+1₎ − x₍⌊h⌋₎), linear between order statistics. Why this one: x₍ₖ₎ lies at
/// p = k/(n + 1), the expected fraction of a further exchangeable draw below it, so an
/// interval between such points covers a new flight with the probability asked for.
/// (h within 1e-9 of an integer is taken as that integer, so decimal confidences land
/// on their order statistic.) For h < 1 or h > n the result is clamped to x₍₁₎ or x₍ₙ₎ and the flag is `true`.
/// `None` for no values or `p` outside [0, 1].
pub fn empirical_quantile(sorted: &[f64], p: f64) -> Option<(f64, bool)> {
    let n = sorted.len();
    if n == 0 || !(0.0..=1.0).contains(&p) {
        return None;
    }
    let mut h = (n as f64 + 1.0) * p;
    // (1 − 0.9)/2 · 20 is 0.9999999999999998 in binary: snap to the order statistic
    // the decimal confidence means.
    if (h - h.round()).abs() < 1e-9 {
        h = h.round();
    }
    if h < 1.0 {
        return Some((sorted[0], true));
    }
    if h > n as f64 {
        return Some((sorted[n - 1], true));
    }
    let k = h.floor() as usize; // 1 ≤ k ≤ n
    let frac = h - k as f64;
    let lo = sorted[k - 1];
    let q = if k == n {
        lo
    } else {
        lo + frac * (sorted[k] - lo)
    };
    Some((q, false))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(errors: Vec<f64>) -> CalibrationConfig {
        CalibrationConfig {
            method: "leave-one-flight-out".into(),
            flights: errors.len(),
            source: "test".into(),
            preflight_charge_error_rel: errors,
            replay_charge_error_rel: None,
        }
    }

    #[test]
    fn quantiles_match_hand_computed_definition_6() {
        // n = 9: x₍ₖ₎ at p = k/10.
        let x = [-0.2, -0.1, -0.05, 0.0, 0.02, 0.03, 0.05, 0.1, 0.3];
        assert_eq!(empirical_quantile(&x, 0.5), Some((0.02, false)));
        assert_eq!(empirical_quantile(&x, 0.1), Some((-0.2, false)));
        assert_eq!(empirical_quantile(&x, 0.9), Some((0.3, false)));
        // p = 0.25: h = 2.5, halfway between x₍₂₎ = −0.1 and x₍₃₎ = −0.05.
        let (q, c) = empirical_quantile(&x, 0.25).unwrap();
        assert!((q - (-0.075)).abs() < 1e-15 && !c, "{q}");
        // p = 0.77: h = 7.7, x₍₇₎ + 0.7 (x₍₈₎ − x₍₇₎) = 0.05 + 0.7 · 0.05 = 0.085.
        let (q, _) = empirical_quantile(&x, 0.77).unwrap();
        assert!((q - 0.085).abs() < 1e-15, "{q}");
        // Beyond the extremes: clamped and flagged.
        assert_eq!(empirical_quantile(&x, 0.05), Some((-0.2, true)));
        assert_eq!(empirical_quantile(&x, 0.95), Some((0.3, true)));
        assert_eq!(empirical_quantile(&x, 1.5), None);
        assert_eq!(empirical_quantile(&[], 0.5), None);
    }

    #[test]
    fn the_90_percent_interval_scales_the_prediction_by_the_error_quantiles() {
        // 19 errors −0.09, −0.08, …, 0.09: h = 20 · 0.05 = 1 → x₍₁₎ = −0.09 and
        // h = 20 · 0.95 = 19 → x₍₁₉₎ = 0.09, unsorted in the file.
        let mut e: Vec<f64> = (-9..=9).map(|i| i as f64 / 100.0).collect();
        e.reverse();
        let c = Calibration::from_config(&cfg(e)).unwrap();
        let i = c.preflight_interval(2.0, 0.9).unwrap();
        assert!((i.lower_ah.unwrap() - 1.82).abs() < 1e-12, "{i:?}");
        assert!((i.upper_ah - 2.18).abs() < 1e-12, "{i:?}");
        assert!(!i.clamped);
        // One-sided 90 %: h = 18 → x₍₁₈₎ = 0.08.
        let u = c.preflight_upper(2.0, 0.9).unwrap();
        assert!(
            u.lower_ah.is_none() && (u.upper_ah - 2.16).abs() < 1e-12,
            "{u:?}"
        );
        // 99 % two-sided needs h = 0.1 and 19.9: beyond 19 flights, flagged.
        assert!(c.preflight_interval(2.0, 0.99).unwrap().clamped);
        assert!(c.preflight_interval(2.0, 1.0).is_none());
        assert!(c.preflight_interval(f64::NAN, 0.9).is_none());
    }

    #[test]
    fn refusals_name_the_key() {
        let e = Calibration::from_config(&cfg(vec![0.0; 4])).unwrap_err();
        assert_eq!(e.field, "calibration.preflight_charge_error_rel");
        let e = Calibration::from_config(&cfg(vec![0.0, 0.1, -1.0, 0.2, 0.3])).unwrap_err();
        assert_eq!(e.field, "calibration.preflight_charge_error_rel[2]");
        let e = Calibration::from_config(&cfg(vec![0.0, 0.1, f64::NAN, 0.2, 0.3])).unwrap_err();
        assert_eq!(e.field, "calibration.preflight_charge_error_rel[2]");
        let mut c = cfg(vec![0.0; 6]);
        c.flights = 5;
        assert_eq!(
            Calibration::from_config(&c).unwrap_err().field,
            "calibration.flights"
        );
        let mut c = cfg(vec![0.0; 6]);
        c.method = "k-fold:1".into();
        assert_eq!(
            Calibration::from_config(&c).unwrap_err().field,
            "calibration.method"
        );
        c.method = "k-fold:5".into();
        assert_eq!(
            Calibration::from_config(&c).unwrap().method,
            CalibrationMethod::KFold { k: 5 }
        );
        let mut c = cfg(vec![0.0; 6]);
        c.replay_charge_error_rel = Some(vec![0.0; 3]);
        assert_eq!(
            Calibration::from_config(&c).unwrap_err().field,
            "calibration.replay_charge_error_rel"
        );
    }
}
