//! A learned rotor-speed residual on top of the physical chain (NeuroBEM's idea: a
//! first-principles model plus a learned correction).
//!
//! The physical chain of `sortie_validate::rotor_speeds` — flatness, the mixer with the fitted
//! aerodynamic moment, the momentum-theory rotor (docs/planner.md#mixer, #rotor-model) — predicts each
//! rotor's speed Ω_i from the required wrench. What it leaves, measured − predicted, is
//! mostly in the yaw mode (T1 + T4 − T2 − T3) and in the collective, and no linear term in
//! the logged state removes it (README, "Validation against real flights"). A
//! [`SpeedResidual`] is an ensemble of small multilayer perceptrons (ReLU hidden layers,
//! identity output) that maps [`N_INPUTS`] wrench-side features of a row ([`INPUTS`]) to a
//! correction of the four orthogonal modes of the predicted speeds ([`MODES`]: collective,
//! roll, pitch, yaw); the rotor speeds become Ω_i + Σ_a c_a·MODES\[a\]\[i\].
//!
//! The weights are fitted outside the project (`studies/neurobem_speed_residual.py`,
//! scikit-learn) on a training split of the logs and stored as JSON next to the vehicle
//! file (`[validation] speed_residual`). The file carries `check` rows — inputs and the
//! ensemble output scikit-learn computed for them — that [`SpeedResidual::check_rows`]
//! exposes so the evaluation here is tested against that independent implementation.
//!
//! Only `sortie validate` applies it: it corrects speeds, not torques, and it is fitted
//! inside one vehicle's flight envelope (leave-one-flight-out it does not transfer to an
//! unseen kind of flight; README).

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sortie_energy::ParamError;

use crate::toml_file::LoadError;

/// Number of input features.
pub const N_INPUTS: usize = 38;

/// The widest layer a file may have (the evaluation's scratch lives on the stack).
pub const MAX_WIDTH: usize = 256;

/// The input features, in order (all body frame, SI units): body air velocity `vx vy vz`
/// (m/s); required collective thrust `thrust_n` (N); the torque the rotors must give
/// `tau_x tau_y tau_z` (N·m, after the aerodynamic moment); body rates `wx wy wz` (rad/s);
/// angular acceleration `dwx dwy dwz` (rad/s²); specific force `ax ay az` (m/s²); the
/// world up axis in the body frame `upx upy upz`; height `z_m` (m); each hub's air
/// velocity along and across its disk `vperp_1..4`, `vpar_1..4` (m/s); the physical
/// chain's predicted speeds `pred_1..4` (rad/s); `speed` = |v|; `vxvy` = vx·vy; the
/// predicted speeds' modes `pred_mode_0..3` = MODES · pred / 4.
pub const INPUTS: [&str; N_INPUTS] = [
    "vx",
    "vy",
    "vz",
    "thrust_n",
    "tau_x",
    "tau_y",
    "tau_z",
    "wx",
    "wy",
    "wz",
    "dwx",
    "dwy",
    "dwz",
    "ax",
    "ay",
    "az",
    "upx",
    "upy",
    "upz",
    "z_m",
    "vperp_1",
    "vperp_2",
    "vperp_3",
    "vperp_4",
    "vpar_1",
    "vpar_2",
    "vpar_3",
    "vpar_4",
    "pred_1",
    "pred_2",
    "pred_3",
    "pred_4",
    "speed",
    "vxvy",
    "pred_mode_0",
    "pred_mode_1",
    "pred_mode_2",
    "pred_mode_3",
];

/// The four orthogonal modes of a rotor vector in NeuroBEM's rotor order (1 back-right,
/// 2 front-right, 3 back-left, 4 front-left): collective, roll, pitch, yaw. Mode a of a
/// vector e is `MODES[a] · e / 4`, and `e = Σ_a mode_a · MODES[a]`.
pub const MODES: [[f64; 4]; 4] = [
    [1.0, 1.0, 1.0, 1.0],
    [-1.0, -1.0, 1.0, 1.0],
    [1.0, -1.0, 1.0, -1.0],
    [1.0, -1.0, -1.0, 1.0],
];

#[derive(Deserialize)]
struct RawLayer {
    weights: Vec<Vec<f64>>,
    bias: Vec<f64>,
}

#[derive(Deserialize)]
struct RawMember {
    layers: Vec<RawLayer>,
}

#[derive(Deserialize)]
struct RawCheck {
    input: Vec<f64>,
    output_modes_rad_s: Vec<f64>,
}

#[derive(Deserialize)]
struct RawFile {
    inputs: Vec<String>,
    input_min: Vec<f64>,
    input_max: Vec<f64>,
    input_mean: Vec<f64>,
    input_scale: Vec<f64>,
    output_scale: Vec<f64>,
    modes: Vec<Vec<f64>>,
    members: Vec<RawMember>,
    #[serde(default)]
    check: Vec<RawCheck>,
}

/// One dense layer: `out = W·x + b`, W row-major (`n_out × n_in`).
#[derive(Debug, Clone, PartialEq)]
struct Dense {
    n_in: usize,
    n_out: usize,
    w: Vec<f64>,
    b: Vec<f64>,
}

/// Relative tolerance of [`SpeedResidual::outside_training_range`] at the range's bounds.
const RANGE_SLACK: f64 = 1e-9;

/// A loaded, validated residual ensemble (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedResidual {
    /// Where it was loaded from.
    pub source: PathBuf,
    min: [f64; N_INPUTS],
    max: [f64; N_INPUTS],
    mean: [f64; N_INPUTS],
    scale: [f64; N_INPUTS],
    output_scale: [f64; 4],
    members: Vec<Vec<Dense>>,
    check: Vec<([f64; N_INPUTS], [f64; 4])>,
}

/// A field error of `file` (the vehicle files' [`LoadError::Param`]).
fn field_error(file: &Path, field: &str, reason: String) -> LoadError {
    LoadError::param(file, ParamError::new(field, reason))
}

fn fixed<const N: usize>(v: &[f64], file: &Path, field: &str) -> Result<[f64; N], LoadError> {
    let bad = |reason: String| field_error(file, field, reason);
    if v.len() != N {
        return Err(bad(format!("{} values, expected {N}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(bad(format!("value {i} is not finite")));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(v);
    Ok(out)
}

impl SpeedResidual {
    /// Loads and validates a residual file (module docs). Errors name the file and the
    /// line (syntax) or the field (inputs not [`INPUTS`], wrong layer sizes, a scale
    /// ≤ 0, a value not finite, modes not [`MODES`]).
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// [`Self::load`] from the text of a file named `source`.
    pub fn from_json(text: &str, source: &Path) -> Result<Self, LoadError> {
        let raw: RawFile = serde_json::from_str(text).map_err(|e| LoadError::Syntax {
            file: source.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let file = source;
        let bad = |field: String, reason: String| field_error(file, &field, reason);
        if raw.inputs.len() != N_INPUTS
            || raw.inputs.iter().zip(INPUTS).any(|(a, b)| a.as_str() != b)
        {
            return Err(bad(
                "inputs".into(),
                format!("expected exactly the features {INPUTS:?}, in this order"),
            ));
        }
        let min = fixed::<N_INPUTS>(&raw.input_min, file, "input_min")?;
        let max = fixed::<N_INPUTS>(&raw.input_max, file, "input_max")?;
        if let Some(i) = (0..N_INPUTS).find(|&i| min[i] > max[i]) {
            return Err(bad(
                "input_max".into(),
                format!("value {i} ({}) is below input_min's ({})", max[i], min[i]),
            ));
        }
        let mean = fixed::<N_INPUTS>(&raw.input_mean, file, "input_mean")?;
        let scale = fixed::<N_INPUTS>(&raw.input_scale, file, "input_scale")?;
        if let Some(i) = scale.iter().position(|&s| s <= 0.0) {
            return Err(bad(
                "input_scale".into(),
                format!("value {i} is {}, expected > 0", scale[i]),
            ));
        }
        let output_scale = fixed::<4>(&raw.output_scale, file, "output_scale")?;
        if raw.modes.len() != 4
            || raw
                .modes
                .iter()
                .zip(MODES)
                .any(|(row, m)| row.as_slice() != m.as_slice())
        {
            return Err(bad(
                "modes".into(),
                format!(
                    "expected {MODES:?} (collective, roll, pitch, yaw in NeuroBEM's rotor order)"
                ),
            ));
        }
        if raw.members.is_empty() {
            return Err(bad("members".into(), "empty, expected ≥ 1 network".into()));
        }
        let mut members = Vec::with_capacity(raw.members.len());
        for (m, member) in raw.members.iter().enumerate() {
            if member.layers.is_empty() {
                return Err(bad(format!("members[{m}].layers"), "empty".into()));
            }
            let mut n_in = N_INPUTS;
            let mut layers = Vec::with_capacity(member.layers.len());
            for (l, layer) in member.layers.iter().enumerate() {
                let field = format!("members[{m}].layers[{l}]");
                let n_out = layer.weights.len();
                if n_out == 0 || n_out > MAX_WIDTH {
                    return Err(bad(
                        format!("{field}.weights"),
                        format!("{n_out} rows, expected 1 to {MAX_WIDTH} (the layer's outputs)"),
                    ));
                }
                if layer.bias.len() != n_out {
                    return Err(bad(
                        format!("{field}.bias"),
                        format!(
                            "{} values, expected {n_out} (one per weight row)",
                            layer.bias.len()
                        ),
                    ));
                }
                let mut w = Vec::with_capacity(n_out * n_in);
                for (r, row) in layer.weights.iter().enumerate() {
                    if row.len() != n_in {
                        return Err(bad(
                            format!("{field}.weights"),
                            format!(
                                "row {r} has {} values, expected {n_in} (the layer's inputs)",
                                row.len()
                            ),
                        ));
                    }
                    w.extend_from_slice(row);
                }
                if let Some(i) = w.iter().chain(&layer.bias).position(|x| !x.is_finite()) {
                    return Err(bad(field, format!("value {i} is not finite")));
                }
                layers.push(Dense {
                    n_in,
                    n_out,
                    w,
                    b: layer.bias.clone(),
                });
                n_in = n_out;
            }
            if n_in != 4 {
                return Err(bad(
                    format!("members[{m}].layers"),
                    format!("the last layer has {n_in} outputs, expected 4 (the modes)"),
                ));
            }
            members.push(layers);
        }
        let mut check = Vec::with_capacity(raw.check.len());
        for (k, c) in raw.check.iter().enumerate() {
            check.push((
                fixed::<N_INPUTS>(&c.input, file, &format!("check[{k}].input"))?,
                fixed::<4>(
                    &c.output_modes_rad_s,
                    file,
                    &format!("check[{k}].output_modes_rad_s"),
                )?,
            ));
        }
        Ok(Self {
            source: source.to_path_buf(),
            min,
            max,
            mean,
            scale,
            output_scale,
            members,
            check,
        })
    }

    /// Number of networks in the ensemble.
    pub fn members(&self) -> usize {
        self.members.len()
    }

    /// Number of weights and biases over all networks.
    pub fn parameters(&self) -> usize {
        self.members
            .iter()
            .flatten()
            .map(|d| d.w.len() + d.b.len())
            .sum()
    }

    /// The file's check rows: inputs and the mode correction the fitting code computed.
    pub fn check_rows(&self) -> &[([f64; N_INPUTS], [f64; 4])] {
        &self.check
    }

    /// The first input of `x` outside the training rows' range (`input_min`, `input_max`),
    /// where the networks extrapolate; None inside. A row within 1e-9 of the range's
    /// width of a bound is inside: the file's bounds are the fitting script's features,
    /// and the same rows' features recomputed here may differ in their last bits.
    pub fn outside_training_range(&self, x: &[f64; N_INPUTS]) -> Option<usize> {
        (0..N_INPUTS).find(|&i| {
            let slack = RANGE_SLACK * (self.max[i] - self.min[i]);
            !(x[i] >= self.min[i] - slack && x[i] <= self.max[i] + slack)
        })
    }

    /// The correction of the four modes (rad/s, [`MODES`] order) for features `x`: the
    /// mean over the networks of `output_scale ⊙ net((x − mean) / scale)`.
    pub fn modes_rad_s(&self, x: &[f64; N_INPUTS]) -> [f64; 4] {
        let mut a = [0.0; MAX_WIDTH];
        let mut b = [0.0; MAX_WIDTH];
        let mut sum = [0.0; 4];
        for layers in &self.members {
            for i in 0..N_INPUTS {
                a[i] = (x[i] - self.mean[i]) / self.scale[i];
            }
            let last = layers.len() - 1;
            for (l, d) in layers.iter().enumerate() {
                for ((out, row), bias) in b.iter_mut().zip(d.w.chunks_exact(d.n_in)).zip(&d.b) {
                    let mut s = *bias;
                    for (w, v) in row.iter().zip(&a[..d.n_in]) {
                        s += w * v;
                    }
                    *out = if l < last { s.max(0.0) } else { s };
                }
                std::mem::swap(&mut a, &mut b);
            }
            for k in 0..4 {
                sum[k] += a[k] * self.output_scale[k];
            }
        }
        let n = self.members.len() as f64;
        sum.map(|s| s / n)
    }

    /// The correction of each rotor's speed (rad/s, rotors 1..4): `Σ_a c_a·MODES[a]`
    /// with c = [`Self::modes_rad_s`].
    pub fn correction_rad_s(&self, x: &[f64; N_INPUTS]) -> [f64; 4] {
        let c = self.modes_rad_s(x);
        std::array::from_fn(|i| (0..4).map(|a| c[a] * MODES[a][i]).sum())
    }
}

/// The modes of a rotor vector: `MODES[a] · e / 4`.
pub fn modes_of(e: &[f64; 4]) -> [f64; 4] {
    std::array::from_fn(|a| (0..4).map(|i| MODES[a][i] * e[i]).sum::<f64>() / 4.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(members: &str) -> String {
        let names: Vec<String> = INPUTS.iter().map(|s| format!("\"{s}\"")).collect();
        let ones = vec!["1.0"; N_INPUTS].join(",");
        let zeros = vec!["0.0"; N_INPUTS].join(",");
        let minus = vec!["-1.0"; N_INPUTS].join(",");
        format!(
            "{{\"inputs\":[{}],\"input_min\":[{minus}],\"input_max\":[{ones}],\"input_mean\":[{zeros}],\"input_scale\":[{ones}],\
             \"output_scale\":[1,2,3,4],\"modes\":[[1,1,1,1],[-1,-1,1,1],[1,-1,1,-1],[1,-1,-1,1]],\
             \"members\":{members}}}",
            names.join(",")
        )
    }

    /// One hidden unit h = relu(x0 − x1), outputs (h, −h, 2h, 0): worked by hand.
    fn hand_net() -> String {
        let mut w1 = vec!["0"; N_INPUTS];
        w1[0] = "1";
        w1[1] = "-1";
        tiny(&format!(
            "[{{\"layers\":[{{\"weights\":[[{}]],\"bias\":[0]}},\
             {{\"weights\":[[1],[-1],[2],[0]],\"bias\":[0,0,0,0.5]}}]}}]",
            w1.join(",")
        ))
    }

    #[test]
    fn forward_pass_matches_a_hand_computation() {
        let r = SpeedResidual::from_json(&hand_net(), Path::new("t.json")).unwrap();
        assert_eq!(r.members(), 1);
        assert_eq!(r.parameters(), N_INPUTS + 1 + 4 + 4);
        let mut x = [0.0; N_INPUTS];
        x[0] = 3.0;
        x[1] = 1.0;
        // h = 2; outputs (2, −2, 4, 0.5) × output_scale (1, 2, 3, 4).
        assert_eq!(r.modes_rad_s(&x), [2.0, -4.0, 12.0, 2.0]);
        // Inside the range [−1, 1] of every input but x0 = 3.
        assert_eq!(r.outside_training_range(&x), Some(0));
        // Just past a bound by more than round-off is outside; by round-off, inside.
        x[0] = 1.0 + 1e-6;
        assert_eq!(r.outside_training_range(&x), Some(0));
        x[0] = 1.0 + 1e-12;
        assert_eq!(r.outside_training_range(&x), None);
        // ReLU: x0 < x1 gives h = 0, only the bias remains.
        x[0] = -1.0;
        assert_eq!(r.outside_training_range(&x), None);
        assert_eq!(r.modes_rad_s(&x), [0.0, 0.0, 0.0, 2.0]);
        // Rotor correction of a pure yaw mode of 2: (+2, −2, −2, +2); modes_of inverts it.
        let c = r.correction_rad_s(&x);
        assert_eq!(c, [2.0, -2.0, -2.0, 2.0]);
        assert_eq!(modes_of(&c), [0.0, 0.0, 0.0, 2.0]);
    }

    #[test]
    fn bad_files_name_the_field() {
        let p = Path::new("r.json");
        let err = |text: &str| SpeedResidual::from_json(text, p).unwrap_err().to_string();
        assert!(err("{").starts_with("r.json:1:"), "{}", err("{"));
        let wrong_width = hand_net().replace("[[1],[-1],[2],[0]]", "[[1],[-1,3],[2],[0]]");
        let e = err(&wrong_width);
        assert!(
            e.contains("members[0].layers[1].weights") && e.contains("row 1 has 2 values"),
            "{e}"
        );
        let three_out = hand_net().replace(
            "[[1],[-1],[2],[0]],\"bias\":[0,0,0,0.5]",
            "[[1],[-1],[2]],\"bias\":[0,0,0]",
        );
        let e = err(&three_out);
        assert!(e.contains("expected 4 (the modes)"), "{e}");
        let e = err(&hand_net().replace("\"input_scale\":[1.0", "\"input_scale\":[0.0"));
        assert!(
            e.contains("field `input_scale`") && e.contains("expected > 0"),
            "{e}"
        );
        let e = err(&hand_net().replace("\"vx\"", "\"vy\""));
        assert!(e.contains("field `inputs`"), "{e}");
        let e = err(&hand_net().replace("[-1,-1,1,1]", "[-1,1,-1,1]"));
        assert!(e.contains("field `modes`"), "{e}");
        let e = err(&hand_net().replace("\"input_max\":[1.0", "\"input_max\":[-2.0"));
        assert!(
            e.contains("field `input_max`") && e.contains("below input_min"),
            "{e}"
        );
        let wide = format!(
            "[{{\"layers\":[{{\"weights\":[{}],\"bias\":[{}]}}]}}]",
            vec![format!("[{}]", vec!["0"; N_INPUTS].join(",")); MAX_WIDTH + 1].join(","),
            vec!["0"; MAX_WIDTH + 1].join(",")
        );
        let e = err(&tiny(&wide));
        assert!(e.contains("257 rows, expected 1 to 256"), "{e}");
        let e = err(&tiny("[]"));
        assert!(e.contains("field `members`"), "{e}");
    }
}
