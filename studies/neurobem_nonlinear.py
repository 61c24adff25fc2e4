#!/usr/bin/env python3
"""Can a learned (nonlinear) residual meet issue 4's NeuroBEM rotor-speed bar?

A bounded feasibility study: gradient-boosted trees (HistGradientBoostingRegressor) and a
small MLP (MLPRegressor) fitted to the rotor-speed residual that the vehicle file
(`missions/vehicles/neurobem-quad.toml`) leaves, measured - predicted, in its four
orthogonal modes (collective, roll, pitch, yaw), on instantaneous features and on
instantaneous plus history features (causal exponential filters and lags of 0.1-3 s).

How to run (nothing here touches the repository or the data folder):

    python3 -m venv /tmp/nbvenv && /tmp/nbvenv/bin/pip install numpy scikit-learn
    export SORTIE_DATA_DIR=/work/shared/data
    cargo run --release -p sortie-validate --features research --example neurobem_export -- /tmp/nb/rows.csv
    nice /tmp/nbvenv/bin/python studies/neurobem_nonlinear.py /tmp/nb/rows.csv [STAGE...]

STAGE is any of `heldout`, `loso` (both: tune, fit, score; ~15 min on two loaded cores),
`seeds` (MLP refits with seeds 1-4), `importance` (permutation of feature groups),
`insample`, `bound2` (the upper bounds; ~7 min for two segments); default: all. Stages
after `heldout` read the tuned hyperparameters from `tuned.json` next to the CSV (written
by `heldout`). Switches (environment): `FEATS=inst|hist`, `MODELS=hgb|mlp`, `DROP=z_m,...`
(leave instantaneous features out), `SEGS=2,5` (bounds of these segments only), `SEED`.
The export prints the vehicle file's held-out figures, and this script recomputes them
from the CSV first (4.03 5.35 6.13 1.47 3.35 6.60 %).

Protocol (issue 4's metric, `rotor_speed_rmse_rel` = RMSE over the four rotors / mean
measured speed, per segment):
- held-out: fit on the first half (by rows) of each of the six segments, pooled; score
  each segment's second half with the correction added to the vehicle file's prediction.
  Hyperparameters and the number of boosting iterations / epochs are chosen only on a
  validation block inside the training halves (the last 20 % of each first half, the
  model fitted on the first 80 %), then the model is refitted on the whole first halves.
- LOSO: with the same hyperparameters, fit on every row of the other five segments and
  score the left-out segment's second half.
- in-sample bound: fit on one held-out half itself (physical features only: no time, no
  row index) and score the same rows; plus 5-fold contiguous-block cross-validation
  inside that half (is the residual a consistent function of the logged state within
  one flight?).
"""

import json
import os
import sys
import time

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

SEGMENTS = ["Figure-8_1", "Race track_1", "Race track_2", "Figure-8_2", "Melon_1", "Figure-8_4"]
# Collective, roll, pitch, yaw over rotors 1 BR, 2 FR, 3 BL, 4 FL (as neurobem_wake.rs).
MODES = np.array([[1, 1, 1, 1], [-1, -1, 1, 1], [1, -1, 1, -1], [1, -1, -1, 1]], float)
INST = (
    "vx vy vz thrust_n tau_x tau_y tau_z wx wy wz dwx dwy dwz ax ay az upx upy upz z_m "
    "vperp_1 vperp_2 vperp_3 vperp_4 vpar_1 vpar_2 vpar_3 vpar_4 pred_1 pred_2 pred_3 pred_4"
).split()
FILTER_TAUS = [0.1, 0.3, 1.0, 3.0]
LAGS_S = [0.1, 0.3, 1.0, 3.0]
VAL_FRACTION = 0.2
SEED = int(os.environ.get("SEED", "0"))
GROUPS = {
    "body air velocity": ["vx", "vy", "vz", "speed", "vxvy"],
    "thrust": ["thrust_n"],
    "torques": ["tau_x", "tau_y", "tau_z"],
    "rates": ["wx", "wy", "wz"],
    "angular acceleration": ["dwx", "dwy", "dwz"],
    "specific force": ["ax", "ay", "az"],
    "tilt (up axis)": ["upx", "upy", "upz"],
    "height": ["z_m"],
    "hub air velocities": [f"vperp_{k}" for k in range(1, 5)] + [f"vpar_{k}" for k in range(1, 5)],
    "predicted speeds": [f"pred_{k}" for k in range(1, 5)] + [f"pred_mode_{a}" for a in range(4)],
}


def load(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name: data[:, j] for j, name in enumerate(header)}


def rel_rmse(err, meas):
    """rotor_speed_rmse_rel in %: err, meas (rows x 4)."""
    return 100.0 * np.sqrt(np.mean(err**2)) / np.mean(meas)


def causal_filters(x, t, seg):
    """Exponential filters (tau in FILTER_TAUS) and lags (LAGS_S) of column x, causal,
    restarted at each segment's first row (filter state = the first value, lag clamped
    to the first row)."""
    n = len(x)
    out = []
    for tau in FILTER_TAUS:
        y = np.empty(n)
        for i in range(n):
            if i == 0 or seg[i] != seg[i - 1]:
                y[i] = x[i]
            else:
                a = min((t[i] - t[i - 1]) / tau, 1.0)
                y[i] = y[i - 1] + a * (x[i] - y[i - 1])
        out.append(y)
    for lag in LAGS_S:
        y = np.empty(n)
        for g in np.unique(seg):
            idx = np.flatnonzero(seg == g)
            tg = t[idx]
            j = np.searchsorted(tg, tg - lag + 1e-9)
            y[idx] = x[idx][np.clip(j, 0, len(idx) - 1)]
        out.append(y)
    return out


def build(d):
    seg = d["seg"].astype(int)
    train = d["train"].astype(bool)
    t = d["t_s"]
    pred = np.stack([d[f"pred_{k}"] for k in range(1, 5)], 1)
    meas = np.stack([d[f"meas_{k}"] for k in range(1, 5)], 1)
    e = meas - pred
    target = e @ MODES.T / 4.0  # modes; e = target @ MODES
    v = np.stack([d["vx"], d["vy"], d["vz"]], 1)
    speed = np.linalg.norm(v, axis=1)
    pm = pred @ MODES.T / 4.0
    inst_cols = [d[c] for c in INST] + [speed, d["vx"] * d["vy"]] + [pm[:, a] for a in range(4)]
    inst_names = INST + ["speed", "vxvy"] + [f"pred_mode_{a}" for a in range(4)]
    hist_sig = {
        "thrust_n": d["thrust_n"],
        "tau_x": d["tau_x"],
        "tau_y": d["tau_y"],
        "tau_z": d["tau_z"],
        "vx": d["vx"],
        "vy": d["vy"],
        "vz": d["vz"],
        "speed": speed,
        "wz": d["wz"],
        "pred_coll": pm[:, 0],
        "pred_yaw": pm[:, 3],
    }
    hist_cols, hist_names = [], []
    for name, x in hist_sig.items():
        for k, y in enumerate(causal_filters(x, t, seg)):
            hist_cols.append(y)
            label = (
                f"f{FILTER_TAUS[k]}" if k < len(FILTER_TAUS) else f"lag{LAGS_S[k - len(FILTER_TAUS)]}"
            )
            hist_names.append(f"{name}_{label}")
    # DROP=a,b: leave these instantaneous features out (ablation).
    drop = [c for c in os.environ.get("DROP", "").split(",") if c]
    keep = [j for j, c in enumerate(inst_names) if c not in drop]
    inst_cols = [inst_cols[j] for j in keep]
    inst_names = [inst_names[j] for j in keep]
    x_inst = np.stack(inst_cols, 1)
    x_hist = np.concatenate([x_inst, np.stack(hist_cols, 1)], 1)
    # Validation block: the last VAL_FRACTION of each segment's training half.
    val = np.zeros(len(t), bool)
    for g in range(6):
        idx = np.flatnonzero((seg == g) & train)
        val[idx[int(round(len(idx) * (1 - VAL_FRACTION))) :]] = True
    return dict(
        seg=seg,
        train=train,
        val=val,
        pred=pred,
        meas=meas,
        e=e,
        target=target,
        X={"inst": x_inst, "hist": x_hist},
        names={"inst": inst_names, "hist": inst_names + hist_names},
    )


def per_segment(D, corr_modes, rows):
    """Held-out rel RMSE per segment of the rows in `rows` with correction (modes)."""
    res = D["e"] - corr_modes @ MODES
    return [
        rel_rmse(res[rows & (D["seg"] == g)], D["meas"][rows & (D["seg"] == g)]) for g in range(6)
    ]


def pooled(D, corr_modes, rows):
    res = D["e"] - corr_modes @ MODES
    return rel_rmse(res[rows], D["meas"][rows])


# ---------------------------------------------------------------------------------------
# Models. Both fit the four modes; the HGB one model per mode, the MLP one model with
# four outputs (targets standardised).

HGB_GRID = [
    dict(max_leaf_nodes=15, min_samples_leaf=200, l2_regularization=1.0),
    dict(max_leaf_nodes=31, min_samples_leaf=100, l2_regularization=1.0),
    dict(max_leaf_nodes=63, min_samples_leaf=50, l2_regularization=0.0),
]
HGB_STEPS = [25, 50, 100, 200, 400, 800]
MLP_GRID = [
    dict(hidden_layer_sizes=(64,), alpha=1e-3),
    dict(hidden_layer_sizes=(128, 64), alpha=1e-3),
    dict(hidden_layer_sizes=(128, 64), alpha=1e-1),
]
MLP_MAX_EPOCHS = 80
MLP_PATIENCE = 10


def hgb_fit(X, Y, params, iters):
    models = []
    for a in range(4):
        m = HistGradientBoostingRegressor(
            learning_rate=0.05, max_iter=iters, early_stopping=False, random_state=SEED, **params
        )
        m.fit(X, Y[:, a])
        models.append(m)
    return lambda Z: np.stack([m.predict(Z) for m in models], 1)


def hgb_tune(D, X):
    """Grid over HGB_GRID and HGB_STEPS (warm start) on the validation block."""
    fit_rows = D["train"] & ~D["val"]
    best = None
    for params in HGB_GRID:
        models = [
            HistGradientBoostingRegressor(
                learning_rate=0.05,
                max_iter=HGB_STEPS[0],
                early_stopping=False,
                warm_start=True,
                random_state=SEED,
                **params,
            )
            for _ in range(4)
        ]
        for it in HGB_STEPS:
            for a, m in enumerate(models):
                m.set_params(max_iter=it)
                m.fit(X[fit_rows], D["target"][fit_rows, a])
            corr = np.zeros_like(D["target"])
            corr[D["val"]] = np.stack([m.predict(X[D["val"]]) for m in models], 1)
            score = pooled(D, corr, D["val"])
            print(f"    hgb {params} iters {it}: val {score:.3f} %", flush=True)
            if best is None or score < best[0]:
                best = (score, params, it)
    return best


def mlp_train(X, Y, params, epochs=None, Xv=None, Yv=None):
    """Adam by epochs (partial_fit); with a validation set, early stopping on it (returns
    the best epoch count); without, exactly `epochs` epochs."""
    sx = StandardScaler().fit(X)
    sy = Y.std(0)
    m = MLPRegressor(
        solver="adam",
        learning_rate_init=1e-3,
        batch_size=256,
        random_state=SEED,
        **params,
    )
    Xs, Ys = sx.transform(X), Y / sy
    rng = np.random.default_rng(SEED)
    best, best_ep, best_state, bad = np.inf, 0, None, 0
    n_ep = epochs if epochs is not None else MLP_MAX_EPOCHS
    for ep in range(1, n_ep + 1):
        perm = rng.permutation(len(Xs))
        m.partial_fit(Xs[perm], Ys[perm])
        if Xv is not None:
            p = m.predict(sx.transform(Xv)) * sy
            score = np.mean((Yv - p) ** 2)
            if score < best:
                best, best_ep, bad = score, ep, 0
                best_state = ([c.copy() for c in m.coefs_], [b.copy() for b in m.intercepts_])
            else:
                bad += 1
                if bad >= MLP_PATIENCE:
                    break
    if best_state is not None:
        m.coefs_, m.intercepts_ = best_state
    return (lambda Z: m.predict(sx.transform(Z)) * sy), best_ep


def mlp_tune(D, X):
    fit_rows = D["train"] & ~D["val"]
    best = None
    for params in MLP_GRID:
        f, ep = mlp_train(
            X[fit_rows], D["target"][fit_rows], params, None, X[D["val"]], D["target"][D["val"]]
        )
        corr = np.zeros_like(D["target"])
        corr[D["val"]] = f(X[D["val"]])
        score = pooled(D, corr, D["val"])
        print(f"    mlp {params} best epoch {ep}: val {score:.3f} %", flush=True)
        if best is None or score < best[0]:
            best = (score, params, ep)
    return best


def fit_model(kind, X, Y, params, n):
    if kind == "hgb":
        return hgb_fit(X, Y, params, n)
    f, _ = mlp_train(X, Y, params, epochs=n)
    return f


def fmt(xs):
    return " ".join(f"{x:.2f}" for x in xs)


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "/tmp/nb/rows.csv"
    stages = sys.argv[2:] or ["heldout", "loso", "seeds", "importance", "insample", "bound2"]
    tuned_path = os.path.join(
        os.path.dirname(os.path.abspath(path)), f"tuned{os.environ.get('DROP', '')}.json"
    )
    t0 = time.time()
    D = build(load(path))
    held = ~D["train"]
    zero = np.zeros_like(D["target"])
    base = per_segment(D, zero, held)
    print(f"rows {len(D['seg'])}, train {D['train'].sum()}, val block {D['val'].sum()}")
    print(f"vehicle file, held-out per segment (from the CSV): {fmt(base)}")
    modes = [
        [100 * np.sqrt(np.mean(D["target"][held & (D["seg"] == g), a] ** 2))
         / np.mean(D["meas"][held & (D["seg"] == g)]) for a in range(4)]
        for g in range(6)
    ]
    print(f"vehicle file, validation block (pooled): {pooled(D, zero, D['val']):.2f} %")
    print("  held-out modes c/r/p/y (%): " + " ".join("/".join(f"{x:.1f}" for x in m) for m in modes))
    tuned = {}
    results = []
    if "heldout" in stages or "loso" in stages:
        # FEATS=inst and MODELS=mlp restrict the runs (defaults: both).
        for feats in os.environ.get("FEATS", "inst,hist").split(","):
            X = D["X"][feats]
            for kind in os.environ.get("MODELS", "hgb,mlp").split(","):
                print(f"tuning {kind} on {feats} ({X.shape[1]} features) ...", flush=True)
                score, params, n = (hgb_tune if kind == "hgb" else mlp_tune)(D, X)
                tuned[(kind, feats)] = (params, n)
                f = fit_model(kind, X[D["train"]], D["target"][D["train"]], params, n)
                corr = f(X)
                row = dict(
                    kind=kind,
                    feats=feats,
                    params=params,
                    n=n,
                    val=score,
                    train=pooled(D, corr, D["train"]),
                    held=pooled(D, corr, held),
                    per=per_segment(D, corr, held),
                )
                if "loso" in stages:
                    loso = []
                    for g in range(6):
                        on = D["seg"] != g
                        fg = fit_model(kind, X[on], D["target"][on], params, n)
                        c = np.zeros_like(D["target"])
                        rows = held & (D["seg"] == g)
                        c[rows] = fg(X[rows])
                        loso.append(per_segment(D, c, held)[g])
                    row["loso"] = loso
                results.append(row)
                print(
                    f"  {kind} {feats} {params} n={n}: val {score:.2f} train {row['train']:.2f} "
                    f"held {row['held']:.2f} | held per seg {fmt(row['per'])} | worst "
                    f"{max(row['per']):.2f}"
                    + (f" | LOSO {fmt(row['loso'])}" if "loso" in row else "")
                    + f"  [{time.time() - t0:.0f} s]",
                    flush=True,
                )
        with open(tuned_path, "w") as f:
            json.dump({f"{k[0]} {k[1]}": v for k, v in tuned.items()}, f)
        print("\n| model | features | chosen | val | train | held-out | held-out per segment | LOSO per segment |")
        print("|---|---|---|---|---|---|---|---|")
        print(f"| none (vehicle file) | – | – | – | – | {pooled(D, zero, held):.2f} % | {fmt(base)} | – |")
        for r in results:
            print(
                f"| {r['kind']} | {r['feats']} ({D['X'][r['feats']].shape[1]}) | {r['params']}, n={r['n']} "
                f"| {r['val']:.2f} % | {r['train']:.2f} % | {r['held']:.2f} % | {fmt(r['per'])} "
                f"| {fmt(r['loso']) if 'loso' in r else '–'} |"
            )
    if not tuned and os.path.exists(tuned_path):
        with open(tuned_path) as f:
            tuned = {tuple(k.split()): tuple(v) for k, v in json.load(f).items()}
    if "seeds" in stages:
        # The MLP depends on its initialisation and minibatch order: refit the tuned
        # configurations with other seeds (hyperparameters and epochs kept).
        print("\nseed spread (tuned hyperparameters, seeds 1-4): held-out | LOSO per segment")
        for (kind, feats), (params, n) in tuned.items():
            if kind != "mlp":
                continue
            X = D["X"][feats]
            for seed in [1, 2, 3, 4]:
                global SEED
                SEED = seed
                f = fit_model(kind, X[D["train"]], D["target"][D["train"]], params, n)
                per = per_segment(D, f(X), held)
                loso = []
                for g in range(6):
                    on = D["seg"] != g
                    fg = fit_model(kind, X[on], D["target"][on], params, n)
                    c = np.zeros_like(D["target"])
                    rows = held & (D["seg"] == g)
                    c[rows] = fg(X[rows])
                    loso.append(per_segment(D, c, held)[g])
                print(f"  {kind} {feats} seed {seed}: held {fmt(per)} (worst {max(per):.2f}) | LOSO {fmt(loso)}",
                      flush=True)
            SEED = 0
    if "importance" in stages:
        # Diagnostic: which feature groups carry the held-out gain of the tuned
        # instantaneous models (permute a group's columns on the held-out rows together).
        rng = np.random.default_rng(0)
        X = D["X"]["inst"]
        names = D["names"]["inst"]
        for kind in ["hgb", "mlp"]:
            if (kind, "inst") not in tuned:
                continue
            params, n = tuned[(kind, "inst")]
            f = fit_model(kind, X[D["train"]], D["target"][D["train"]], params, n)
            ref = per_segment(D, f(X), held)
            print(f"\npermutation importance, {kind} inst (held-out per segment; reference {fmt(ref)})")
            for group, cols in GROUPS.items():
                Xp = X.copy()
                idx = np.flatnonzero(held)
                perm = rng.permutation(idx)
                for c in (c for c in cols if c in names):
                    Xp[idx, names.index(c)] = X[perm, names.index(c)]
                print(f"  {group:22} permuted: {fmt(per_segment(D, f(Xp), held))}", flush=True)
    if "insample" in stages:
        # Upper bound: one held-out half at a time, physical features only.
        print("\nin-sample bound on each held-out half (fit and score the same rows; "
              "and 5-fold contiguous-block CV inside the half)")
        print("| segment | vehicle file | HGB in-sample inst | HGB in-sample hist | MLP in-sample hist | HGB block-CV hist |")
        print("|---|---|---|---|---|---|")
        big = dict(max_leaf_nodes=63, min_samples_leaf=20, l2_regularization=0.0)
        # SEGS=2,5 restricts the bound to Race track_2 and Figure-8_4.
        for g in [int(x) for x in os.environ.get("SEGS", "0,1,2,3,4,5").split(",")]:
            rows = held & (D["seg"] == g)
            out = [base[g]]
            for feats in ["inst", "hist"]:
                X = D["X"][feats][rows]
                f = hgb_fit(X, D["target"][rows], big, 400)
                c = np.zeros_like(D["target"])
                c[rows] = f(X)
                out.append(per_segment(D, c, held)[g])
            X = D["X"]["hist"][rows]
            f, _ = mlp_train(X, D["target"][rows], dict(hidden_layer_sizes=(256, 128), alpha=1e-5),
                             epochs=60)
            c = np.zeros_like(D["target"])
            c[rows] = f(X)
            out.append(per_segment(D, c, held)[g])
            # Contiguous-block CV: 5 chunks of the half, each predicted by a model of the
            # other four.
            idx = np.flatnonzero(rows)
            c = np.zeros_like(D["target"])
            for chunk in np.array_split(idx, 5):
                fit_idx = np.setdiff1d(idx, chunk)
                p = tuned.get(("hgb", "hist"), (HGB_GRID[1], 200))
                f = hgb_fit(D["X"]["hist"][fit_idx], D["target"][fit_idx], p[0], p[1])
                c[chunk] = f(D["X"]["hist"][chunk])
            out.append(per_segment(D, c, held)[g])
            print(f"| {SEGMENTS[g]} | " + " | ".join(f"{x:.2f} %" for x in out) + " |", flush=True)
    if "bound2" in stages:
        # The same bound at the capacity tuned for the held-out split (HGB inst, and the
        # MLP inst at 30 epochs), and 5-fold CV with 1 s blocks dealt round-robin to the
        # folds (interpolation between neighbouring seconds of the same half).
        print("\nbound at the tuned capacity, instantaneous features (held-out halves)")
        print("| segment | vehicle file | HGB in-sample | MLP in-sample | HGB 1 s-block CV |")
        print("|---|---|---|---|---|")
        hp, hn = tuned.get(("hgb", "inst"), (HGB_GRID[0], 800))
        mp, _ = tuned.get(("mlp", "inst"), (MLP_GRID[2], 7))
        X = D["X"]["inst"]
        t = load_time(path)
        for g in [int(x) for x in os.environ.get("SEGS", "0,1,2,3,4,5").split(",")]:
            rows = held & (D["seg"] == g)
            idx = np.flatnonzero(rows)
            out = [base[g]]
            c = np.zeros_like(D["target"])
            c[idx] = hgb_fit(X[idx], D["target"][idx], hp, hn)(X[idx])
            out.append(per_segment(D, c, held)[g])
            c = np.zeros_like(D["target"])
            c[idx] = fit_model("mlp", X[idx], D["target"][idx], mp, 30)(X[idx])
            out.append(per_segment(D, c, held)[g])
            block = np.floor(t[idx] - t[idx][0]).astype(int) % 5
            c = np.zeros_like(D["target"])
            for k in range(5):
                fi, pi = idx[block != k], idx[block == k]
                c[pi] = hgb_fit(X[fi], D["target"][fi], hp, hn)(X[pi])
            out.append(per_segment(D, c, held)[g])
            print(f"| {SEGMENTS[g]} | " + " | ".join(f"{x:.2f} %" for x in out) + " |", flush=True)
    print(f"done in {time.time() - t0:.0f} s")


def load_time(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=[header.index("t_s")])


if __name__ == "__main__":
    main()
