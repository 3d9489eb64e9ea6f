#!/usr/bin/env python3
"""MuJoCo's own cost of a pusher episode, the yardstick of the backends' speed target (issue 16,
docs/engines.md §4).

Loads the pusher MJCF that the exporter wrote (`make mujoco-reference` runs it; default
`target/mujoco-export/pusher-<condition>.json`), sets the physics step and integrator, and times
a 100-control-step episode of the exported `push` sequence (the control held over the substeps of
each 0.05 s control step) three ways: MuJoCo's C rollout loop (`mujoco.rollout`), `mj_step` from a
Python loop, and the same loop with RK4. Prints the best of `--repeats` runs in ms per episode.

Usage (the Makefile's `mujoco-speed` target uses the venv of `mujoco-reference`):

    python scripts/mujoco_speed.py [--h 0.01] [--condition 0] [--repeats 50] [--export DIR]
"""

import argparse
import json
import pathlib
import time

import mujoco
import mujoco.rollout
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
CONTROL_PERIOD = 0.05


def best_of(repeats, run):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--h", type=float, default=0.01, help="physics step, s")
    parser.add_argument("--condition", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--export", default=str(ROOT / "target/mujoco-export"))
    args = parser.parse_args()
    case = json.loads((pathlib.Path(args.export) / f"pusher-{args.condition}.json").read_text())
    seq = next(s for s in case["sequences"] if s["name"] == "push")
    substeps = round(CONTROL_PERIOD / args.h)
    ctrl = np.repeat(np.asarray(seq["ctrl"], dtype=np.float64), substeps, axis=0)
    print(f"MuJoCo {mujoco.__version__}: pusher condition {args.condition}, h = {args.h} s, "
          f"{substeps} steps per control step, {len(seq['ctrl'])} control steps per episode")
    for integrator in ["Euler", "RK4"]:
        model = mujoco.MjModel.from_xml_string(case["mjcf"])
        model.opt.timestep = args.h
        model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        data = mujoco.MjData(model)
        qadr = [model.jnt_qposadr[model.joint(n).id] for n in case["joints"]]

        def reset():
            mujoco.mj_resetData(model, data)
            data.qpos[qadr] = seq["q0"]
            mujoco.mj_forward(model, data)

        def python_loop():
            reset()
            for u in ctrl:
                data.ctrl[:] = u
                mujoco.mj_step(model, data)

        reset()
        state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)

        def c_loop():
            mujoco.rollout.rollout(model, data, state, ctrl[None, :, :])

        print(f"{integrator}: C rollout {1e3 * best_of(args.repeats, c_loop):.2f} ms, "
              f"Python loop {1e3 * best_of(args.repeats, python_loop):.2f} ms per episode")


if __name__ == "__main__":
    main()
