#!/usr/bin/env python3
"""Fits the learned rotor-speed residual of `missions/vehicles/neurobem-quad.toml`.

The vehicle file's physical chain (flatness -> required wrench -> mixer with the fitted
aerodynamic moment -> momentum-theory rotor) leaves a rotor-speed residual, measured -
predicted, that no linear term removes (README, "Validation against real flights"). This
script fits an ensemble of small multilayer perceptrons to that residual, in its four
orthogonal modes (collective, roll, pitch, yaw), from wrench-side features only, on the
TRAINING SET of the vehicle file (the first half, by rows, of each of the six stored
NeuroBEM segments), and writes the weights to
`missions/vehicles/neurobem-quad.speed-residual.json`, which `sortie validate` evaluates
in Rust (`sortie_planner::validate::residual::SpeedResidual`). The second halves are never
used: not to fit, not to choose the number of epochs.

Run (numpy and scikit-learn are not project dependencies; use a throw-away venv):

    python3 -m venv /tmp/nbvenv && /tmp/nbvenv/bin/pip install numpy==2.4.6 scikit-learn==1.9.1
    export SORTIE_DATA_DIR=/path/to/shared/data
    cargo run --release -p sortie-validate --features research --example neurobem_export -- /tmp/nb/rows.csv
    /tmp/nbvenv/bin/python studies/neurobem_speed_residual.py /tmp/nb/rows.csv \
        missions/vehicles/neurobem-quad.speed-residual.json
    /tmp/nbvenv/bin/python studies/neurobem_speed_residual.py --loso /tmp/nb/rows.csv

Model: MEMBERS networks 38 -> 32 -> 32 -> 4 (ReLU, identity output), inputs standardised
over the training halves, targets divided by their standard deviation; Adam (learning
rate 1e-3, batches of 256, L2 alpha 0.1), one `partial_fit` per epoch over a seeded
permutation. Member k uses seed k. Its number of epochs is chosen on a validation block
inside the training halves (the last 20 % of each first half; the network fitted on the
first 80 %; best epoch, patience 10), then it is refitted from scratch on the whole first
halves for exactly that many epochs. The ensemble's correction is the mean of the members'.

The file also carries the training rows' range of every input (`input_min`, `input_max`:
`sortie validate` counts the rows outside it, where the networks extrapolate) and `check`: eight feature rows (from the held-out halves) with the
ensemble output scikit-learn computes for them, so the Rust evaluation is tested against
an independent implementation.
"""

import json
import os
import sys

# One BLAS thread: the same bytes out on every run.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import sklearn  # noqa: E402
from sklearn.neural_network import MLPRegressor  # noqa: E402

# Collective, roll, pitch, yaw over rotors 1 BR, 2 FR, 3 BL, 4 FL: mode a of a rotor
# vector e is (MODES[a] . e) / 4 and e = modes @ MODES.
MODES = np.array([[1, 1, 1, 1], [-1, -1, 1, 1], [1, -1, 1, -1], [1, -1, -1, 1]], float)
EXPORTED = (
    "vx vy vz thrust_n tau_x tau_y tau_z wx wy wz dwx dwy dwz ax ay az upx upy upz z_m "
    "vperp_1 vperp_2 vperp_3 vperp_4 vpar_1 vpar_2 vpar_3 vpar_4 pred_1 pred_2 pred_3 pred_4"
).split()
INPUTS = EXPORTED + ["speed", "vxvy", "pred_mode_0", "pred_mode_1", "pred_mode_2", "pred_mode_3"]
HIDDEN = (32, 32)
ALPHA = 0.1
MEMBERS = 5
VAL_FRACTION = 0.2
MAX_EPOCHS = 80
PATIENCE = 10


def load(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name: data[:, j] for j, name in enumerate(header)}


def features(d):
    pred = np.stack([d[f"pred_{k}"] for k in range(1, 5)], 1)
    pm = pred @ MODES.T / 4.0
    speed = np.sqrt(d["vx"] ** 2 + d["vy"] ** 2 + d["vz"] ** 2)
    cols = [d[c] for c in EXPORTED] + [speed, d["vx"] * d["vy"]] + [pm[:, a] for a in range(4)]
    return np.stack(cols, 1)


def rel_rmse(err, meas):
    return 100.0 * np.sqrt(np.mean(err**2)) / np.mean(meas)


def standardise(x):
    mean = x.mean(0)
    scale = x.std(0)
    scale[scale == 0.0] = 1.0
    return mean, scale


def train(xs, ys, seed, epochs, xv=None, yv=None):
    """Adam by epochs on standardised inputs xs and scaled targets ys; with a validation
    set, returns the best epoch count; otherwise the network after `epochs` epochs."""
    m = MLPRegressor(
        hidden_layer_sizes=HIDDEN,
        alpha=ALPHA,
        solver="adam",
        learning_rate_init=1e-3,
        batch_size=256,
        random_state=seed,
    )
    rng = np.random.default_rng(seed)
    best, best_ep, bad = np.inf, 0, 0
    for ep in range(1, epochs + 1):
        perm = rng.permutation(len(xs))
        m.partial_fit(xs[perm], ys[perm])
        if xv is not None:
            score = np.mean((yv - m.predict(xv)) ** 2)
            if score < best:
                best, best_ep, bad = score, ep, 0
            else:
                bad += 1
                if bad >= PATIENCE:
                    break
    return best_ep if xv is not None else m


def val_block(seg, rows):
    """The last VAL_FRACTION of each segment's rows in `rows`."""
    val = np.zeros(len(seg), bool)
    for g in np.unique(seg[rows]):
        idx = np.flatnonzero((seg == g) & rows)
        val[idx[int(round(len(idx) * (1 - VAL_FRACTION))) :]] = True
    return val


def fit_ensemble(x, target, rows, val, log=print):
    """MEMBERS networks fitted on `rows`, each with its epochs chosen on `val` (a part of
    `rows`, the networks then fitted on rows & ~val). Returns (predict, members, mean,
    scale, y_scale)."""
    fit = rows & ~val
    mean, scale = standardise(x[rows])
    y_scale = target[rows].std(0)
    mf, sf = standardise(x[fit])
    yf = target[fit].std(0)
    members = []
    for seed in range(MEMBERS):
        ep = train(
            (x[fit] - mf) / sf, target[fit] / yf, seed, MAX_EPOCHS, (x[val] - mf) / sf, target[val] / yf
        )
        net = train((x[rows] - mean) / scale, target[rows] / y_scale, seed, ep)
        members.append((net, ep))
        log(f"member {seed}: {ep} epochs")

    def predict(z):
        zs = (z - mean) / scale
        return np.mean([net.predict(zs) * y_scale for net, _ in members], 0)

    return predict, members, mean, scale, y_scale


def loso(d):
    """Leave one segment out: fit on every row of the other five, score the left-out
    segment's second half (the rows the shipped file holds out)."""
    seg = d["seg"].astype(int)
    is_train = d["train"].astype(bool)
    x, pred, meas, target = arrays(d)
    out = []
    for g in range(6):
        rows = seg != g
        predict, _, _, _, _ = fit_ensemble(x, target, rows, val_block(seg, rows), log=lambda _: None)
        score = (seg == g) & ~is_train
        corr = predict(x[score])
        out.append(rel_rmse(meas[score] - pred[score] - corr @ MODES, meas[score]))
        print(f"LOSO {g}: {out[-1]:.2f} %", flush=True)
    print("LOSO rotor_speed_rmse_rel % (left-out segment's second half):", " ".join(f"{v:.2f}" for v in out))


def arrays(d):
    x = features(d)
    pred = np.stack([d[f"pred_{k}"] for k in range(1, 5)], 1)
    meas = np.stack([d[f"meas_{k}"] for k in range(1, 5)], 1)
    target = (meas - pred) @ MODES.T / 4.0
    return x, pred, meas, target


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--loso":
        loso(load(sys.argv[2]))
        return
    csv_path, out_path = sys.argv[1], sys.argv[2]
    d = load(csv_path)
    seg = d["seg"].astype(int)
    is_train = d["train"].astype(bool)
    x, pred, meas, target = arrays(d)
    ensemble, members, mean, scale, y_scale = fit_ensemble(
        x, target, is_train, val_block(seg, is_train)
    )

    held = ~is_train
    corr = np.zeros_like(target)
    corr[held] = ensemble(x[held])
    before = [rel_rmse((meas - pred)[held & (seg == g)], meas[held & (seg == g)]) for g in range(6)]
    after = [
        rel_rmse((meas - pred - corr @ MODES)[held & (seg == g)], meas[held & (seg == g)])
        for g in range(6)
    ]
    print("held-out rotor_speed_rmse_rel %, vehicle file:   ", " ".join(f"{v:.2f}" for v in before))
    print("held-out rotor_speed_rmse_rel %, with residual:  ", " ".join(f"{v:.2f}" for v in after))

    rows = np.flatnonzero(held)[:: max(1, held.sum() // 8)][:8]
    out = {
        "description": (
            "Learned rotor-speed residual of neurobem-quad.toml: an ensemble of MLPs "
            "fitted by studies/neurobem_speed_residual.py on the first half (by rows) of "
            "each of the six stored NeuroBEM segments; output = correction of the "
            "collective, roll, pitch and yaw modes of the predicted rotor speeds (rad/s)."
        ),
        "fitted_with": f"scikit-learn {sklearn.__version__}, numpy {np.__version__}",
        "inputs": INPUTS,
        "input_min": x[is_train].min(0).tolist(),
        "input_max": x[is_train].max(0).tolist(),
        "input_mean": mean.tolist(),
        "input_scale": scale.tolist(),
        "output_scale": y_scale.tolist(),
        "modes": MODES.tolist(),
        "members": [
            {
                "seed": seed,
                "epochs": ep,
                "layers": [
                    {"weights": w.T.tolist(), "bias": b.tolist()}
                    for w, b in zip(net.coefs_, net.intercepts_)
                ],
            }
            for seed, (net, ep) in enumerate(members)
        ],
        "check": [{"input": x[i].tolist(), "output_modes_rad_s": ensemble(x[i : i + 1])[0].tolist()} for i in rows],
    }
    with open(out_path, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
