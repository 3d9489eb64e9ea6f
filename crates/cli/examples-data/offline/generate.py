#!/usr/bin/env python3
"""Toy data for `pilqr update` (the offline / real-robot workflow). Python 3, standard library only.

The toy system: a 1-D point mass of mass 1 kg, control period dt = 0.1 s,
state x = [position p (m), velocity v (m/s)], action u = force (N), horizon T = 4:

    p_{t+1} = p_t + dt v_t                 + w_p,   w_p ~ N(0, 0.01²)
    v_{t+1} = v_t + dt u_t                 + w_v,   w_v ~ N(0, 0.01²)
    x_0     = [1, 0] + N(0, 0.1² I)

(x_{t+1} uses the current velocity and force: explicit Euler, a linear system.)
A sample has T states and T actions; the last action is costed but never executed.

Controller (lingauss TVLG): u_t = K_t x_t + k_t + chol_tᵀ ε_t, ε_t ~ N(0, I), chol_t the UPPER
Cholesky factor of pol_covar_t (Σ = cholᵀ chol). The initial policy: K_t = [[-0.5, -1]],
k_t = [0], pol_covar_t = [[0.25]] for every t.

Cost per step: l = ½ (x − x*)ᵀ Q (x − x*) + ½ r u², x* = [0, 0], Q = diag(1, 0.1), r = 0.01, so
lx = Q (x − x*), lu = r u, lxx = Q, luu = [[r]], lux = [[0, 0]].

Every number is rounded to 6 decimals before it is used further (x_t, ε_t, then u_t from the
rounded values), so the files are consistent to 5e-7 and readable.

Usage (from the repository root):
    python3 crates/cli/examples-data/offline/generate.py all [DIR]   # writes policy.json, samples.json
                                                        # and cost.json into DIR (default: here)
    python3 crates/cli/examples-data/offline/generate.py policy > policy.json
    python3 crates/cli/examples-data/offline/generate.py samples POLICY.json SEED > samples.json
    python3 crates/cli/examples-data/offline/generate.py cost SAMPLES.json > cost.json

`samples` draws N = 8 trajectories of the toy system from any lingauss policy file of this shape
(e.g. the `--out` of the last `pilqr update`), seeded by SEED (the committed samples.json: seed 1).
"""

import json
import math
import os
import random
import sys

T, DX, DU, N = 4, 2, 1, 8
DT = 0.1
X0_MEAN, X0_STD = [1.0, 0.0], 0.1
PROCESS_STD = 0.01
X_STAR = [0.0, 0.0]
Q = [[1.0, 0.0], [0.0, 0.1]]
R = 0.01
COMMITTED_SEED = 1


def rnd(v):
    r = round(v, 6)
    return 0.0 if r == 0 else r  # no "-0.0" in the files


def initial_policy():
    return {
        "K": [[[-0.5, -1.0]] for _ in range(T)],
        "k": [[0.0] for _ in range(T)],
        "pol_covar": [[[0.25]] for _ in range(T)],
    }


def chol_upper(s):
    """Upper triangular U with Uᵀ U = s."""
    n = len(s)
    u = [[0.0] * n for _ in range(n)]
    for i in range(n):
        d = s[i][i] - sum(u[k][i] ** 2 for k in range(i))
        if d <= 0:
            raise ValueError("pol_covar is not positive definite")
        u[i][i] = math.sqrt(d)
        for j in range(i + 1, n):
            u[i][j] = (s[i][j] - sum(u[k][i] * u[k][j] for k in range(i))) / u[i][i]
    return u


def step(x, u, rng):
    p, v = x
    return [
        rnd(p + DT * v + rng.gauss(0.0, PROCESS_STD)),
        rnd(v + DT * u[0] + rng.gauss(0.0, PROCESS_STD)),
    ]


def samples(policy, seed):
    K, k, S = policy["K"], policy["k"], policy["pol_covar"]
    if len(K) != T or len(K[0]) != DU or len(K[0][0]) != DX:
        raise ValueError(f"the policy must have T = {T}, dU = {DU}, dX = {DX}")
    chol = policy.get("chol_pol_covar") or [chol_upper(s) for s in S]
    rng = random.Random(seed)
    X, U, E = [], [], []
    for _ in range(N):
        x = [rnd(m + rng.gauss(0.0, X0_STD)) for m in X0_MEAN]
        xs, us, es = [], [], []
        for t in range(T):
            eps = [rnd(rng.gauss(0.0, 1.0)) for _ in range(DU)]
            u = [
                rnd(
                    sum(K[t][i][j] * x[j] for j in range(DX))
                    + k[t][i]
                    + sum(chol[t][a][i] * eps[a] for a in range(DU))  # (cholᵀ ε)_i
                )
                for i in range(DU)
            ]
            xs.append(x)
            us.append(u)
            es.append(eps)
            if t + 1 < T:
                x = step(x, u, rng)
        X.append(xs)
        U.append(us)
        E.append(es)
    return {"X": X, "U": U, "noise": E}


def cost(s):
    out = {"l": [], "lx": [], "lu": [], "lxx": [], "luu": [], "lux": []}
    for xs, us in zip(s["X"], s["U"]):
        l, lx, lu = [], [], []
        for x, u in zip(xs, us):
            d = [x[i] - X_STAR[i] for i in range(DX)]
            qd = [sum(Q[i][j] * d[j] for j in range(DX)) for i in range(DX)]
            l.append(rnd(0.5 * sum(d[i] * qd[i] for i in range(DX)) + 0.5 * R * u[0] ** 2))
            lx.append([rnd(v) for v in qd])
            lu.append([rnd(R * u[0])])
        out["l"].append(l)
        out["lx"].append(lx)
        out["lu"].append(lu)
        out["lxx"].append([Q for _ in xs])
        out["luu"].append([[[R]] for _ in xs])
        out["lux"].append([[[0.0] * DX] for _ in xs])
    return out


def dumps(value):
    """Pretty JSON, with any list that fits in 72 characters on one line."""

    def fmt(v, indent):
        pad, end = "  " * (indent + 1), "\n" + "  " * indent
        if isinstance(v, dict):
            items = [f"{pad}{json.dumps(key)}: {fmt(val, indent + 1)}" for key, val in v.items()]
            return "{\n" + ",\n".join(items) + end + "}"
        one_line = json.dumps(v)
        if not isinstance(v, list) or len(one_line) <= 72:
            return one_line
        return "[\n" + ",\n".join(pad + fmt(e, indent + 1) for e in v) + end + "]"

    return fmt(value, 0) + "\n"


def read(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def main(argv):
    mode = argv[1] if len(argv) > 1 else "all"
    if mode == "policy" and len(argv) == 2:
        sys.stdout.write(dumps(initial_policy()))
    elif mode == "samples" and len(argv) == 4:
        sys.stdout.write(dumps(samples(read(argv[2]), int(argv[3]))))
    elif mode == "cost" and len(argv) == 3:
        sys.stdout.write(dumps(cost(read(argv[2]))))
    elif mode == "all" and len(argv) <= 3:
        folder = argv[2] if len(argv) == 3 else os.path.dirname(os.path.abspath(__file__))
        p = initial_policy()
        s = samples(p, COMMITTED_SEED)
        for name, value in [("policy", p), ("samples", s), ("cost", cost(s))]:
            path = os.path.join(folder, name + ".json")
            with open(path, "w", encoding="utf-8") as f:
                f.write(dumps(value))
            print(f"wrote {path}")
    else:
        sys.stderr.write("usage" + __doc__.split("Usage", 1)[1])
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
