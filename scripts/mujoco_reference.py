#!/usr/bin/env python3
"""MuJoCo reference trajectories for the backends' yardstick tests (docs/engines.md §3.7).

Runs the exporter (`cargo run -p tasks --example export_mjcf`), which writes for the reacher, each
pusher condition and the door (condition 0) the scene's MJCF (`physics::mjcf::to_mjcf`), our
`Model::mass_matrix` at a few configurations and fixed control sequences. For every case this
script

* loads the MJCF with MuJoCo (also that of physics' conformance scenes, exported with mass
  matrices only) and checks MuJoCo's joint-space mass matrix (`mj_fullM`, joints
  matched by name, so in our model order) against ours: the largest relative error
  `max|ΔM| / max|M|` is printed, and above 1e-6 the script fails;
* checks the MJCF's response to a held control against the values docs/tasks.md quotes from the
  original MuJoCo models (reacher §1.1, pusher §2.1; within 1 %), and the door's mass matrix at x₀
  against the one quoted from the original `pr2_arm3d_door.xml` (§3.1; within 1e-4 of the largest
  entry, the quoted rounding);
* replays every control sequence from its initial state (the control held over `substeps` physics
  steps, as our engines do) and records per control step the joint positions and velocities, the
  block's world position (pusher), the first control step with a MuJoCo contact and the first one
  after which the block has moved; contact-free sequences must have no contact, contact sequences
  must move the block (pusher) or open the door beyond OPENED_BEYOND = -0.2 rad (door), and no
  sequence may come within 0.05 of a joint limit (MuJoCo's limits are soft, our engines' hard; a
  quarter of the range for narrower ones, the door's wrist roll of +-0.04 rad). A bound the
  sequence starts on (the door's hinge, shut at its closed limit) is the joint's rest stop: it may
  be reached, and the largest penetration past it is printed;
* writes `<task>-<condition>.json` to the output folder (default
  `crates/tasks/tests/data/mujoco/`) with the MuJoCo version, integrator, timestep, substeps and
  the SHA-256 of the MJCF text, so a test can tell when the scene has changed.

Controls are rounded to 10 significant digits before they are replayed and stored, so the tests
replay exactly what MuJoCo did; states are stored to 10 significant digits.

Usage (the Makefile's `mujoco-reference` target makes the venv with `mujoco` and `numpy`):

    python scripts/mujoco_reference.py [--integrator rk4|euler] [--out DIR] [--export DIR]
"""

import argparse
import hashlib
import json
import pathlib
import subprocess
import sys

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
MASS_TOLERANCE = 1e-6
LIMIT_CLEARANCE = 0.05
BLOCK_MOVED = 1e-9
OPENED_BEYOND = -0.2  # rad: a door contact sequence must open the door further


def sig(x, digits=10):
    """x rounded to `digits` significant digits (a float that prints short)."""
    return float(f"{x:.{digits}g}")


def fail(msg):
    print(f"mujoco_reference: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def joint_addresses(model, names):
    """qpos and dof addresses of our joints (model order), found by name."""
    qadr, dadr = [], []
    for name in names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            fail(f"joint {name!r} not in the MJCF")
        qadr.append(int(model.jnt_qposadr[jid]))
        dadr.append(int(model.jnt_dofadr[jid]))
    if len(names) != model.nq or model.nq != model.nv:
        fail(f"our {len(names)} joints against MuJoCo's nq {model.nq}, nv {model.nv}")
    return qadr, dadr


def mass_matrix_error(model, data, case, qadr, dadr):
    worst = 0.0
    for entry in case["mass_matrices"]:
        mujoco.mj_resetData(model, data)
        data.qpos[qadr] = entry["q"]
        mujoco.mj_forward(model, data)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        ours = np.array(entry["M"])
        theirs = full[np.ix_(dadr, dadr)]
        worst = max(worst, np.abs(theirs - ours).max() / np.abs(ours).max())
    return worst


def limit_violation(model, names, q, q0):
    """The first joint within its clearance of its range, as a message, or None.

    The clearance is LIMIT_CLEARANCE, or a quarter of the range if that is less; a bound the joint
    starts on (`q0`) is its rest stop and not checked.
    """
    for k, name in enumerate(names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if model.jnt_limited[jid]:
            lo, hi = model.jnt_range[jid]
            clearance = min(LIMIT_CLEARANCE, 0.25 * (hi - lo))
            low = q0[k] != lo and q[k] < lo + clearance
            high = q0[k] != hi and q[k] > hi - clearance
            if low or high:
                return f"joint {name!r} at {q[k]:.4f}, range [{lo}, {hi}], clearance {clearance}"
    return None


def rest_penetration(model, names, q, q0):
    """How far past the bounds the joints started on (their rest stops) `q` is."""
    worst = 0.0
    for k, name in enumerate(names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if model.jnt_limited[jid]:
            lo, hi = model.jnt_range[jid]
            if q0[k] == lo:
                worst = max(worst, lo - q[k])
            if q0[k] == hi:
                worst = max(worst, q[k] - hi)
    return worst


def replay(model, data, case, seq, qadr, dadr):
    names = case["joints"]
    substeps = case["substeps"]
    block = None
    if case["block_body"] is not None:
        block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, case["block_body"])
    mujoco.mj_resetData(model, data)
    data.qpos[qadr] = seq["q0"]
    data.qvel[dadr] = seq["qd0"]
    mujoco.mj_forward(model, data)
    ctrl = [[sig(u) for u in row] for row in seq["ctrl"]]
    qs, qds, blocks = [], [], []
    first_contact, first_motion = None, None
    block0 = data.xpos[block].copy() if block is not None else None
    hinge = names.index(case["hinge_joint"]) if case.get("hinge_joint") else None
    penetration = 0.0

    def record():
        qs.append([sig(v) for v in data.qpos[qadr]])
        qds.append([sig(v) for v in data.qvel[dadr]])
        if block is not None:
            blocks.append([sig(v) for v in data.xpos[block]])

    record()
    for t, u in enumerate(ctrl):
        data.ctrl[:] = u
        for _ in range(substeps):
            mujoco.mj_step(model, data)
            if data.ncon > 0 and first_contact is None:
                first_contact = t
        if not np.all(np.isfinite(data.qpos)):
            fail(f"{seq['name']}: MuJoCo diverged at control step {t}")
        if block is not None and first_motion is None:
            if np.abs(data.xpos[block] - block0).max() > BLOCK_MOVED:
                first_motion = t
        violation = limit_violation(model, names, data.qpos[qadr], seq["q0"])
        penetration = max(penetration, rest_penetration(model, names, data.qpos[qadr], seq["q0"]))
        if violation:
            fail(f"{case['task']}-{case['condition']} {seq['name']}: step {t}: {violation}")
        record()
    out = {
        "name": seq["name"],
        "kind": seq["kind"],
        "q0": seq["q0"],
        "qd0": seq["qd0"],
        "ctrl": ctrl,
        "q": qs,
        "qd": qds,
        "first_contact_step": first_contact,
    }
    if block is not None:
        out["block_pos"] = blocks
        out["first_block_motion_step"] = first_motion
    label = f"{case['task']}-{case['condition']} {seq['name']}"
    if seq["kind"] == "contact-free" and first_contact is not None:
        fail(f"{label}: contact-free sequence touches at control step {first_contact}")
    if penetration > 0.0:
        print(f"  {label}: at most {penetration:.2e} past a rest stop (MuJoCo's soft limit)")
    if seq["kind"] == "contact" and hinge is not None:
        angles = [q[hinge] for q in qs]
        opened = min(angles)
        moves = next((t - 1 for t, a in enumerate(angles) if a < -1e-9), None)
        if opened > OPENED_BEYOND:
            fail(f"{label}: the contact sequence opens the door only to {opened:.3f} rad")
        print(
            f"  {label}: first contact at step {first_contact}, door moves from step {moves}, "
            f"minimum hinge angle {opened:.4f} rad at step {angles.index(opened) - 1}"
        )
    elif seq["kind"] == "contact":
        moved = np.linalg.norm(np.array(blocks[-1]) - block0)
        if first_motion is None or moved < 0.05:
            fail(f"{label}: the contact sequence moves the block only {moved:.3g} m")
        print(
            f"  {label}: first contact at step {first_contact}, block moves from step "
            f"{first_motion}, {moved:.3f} m in the end"
        )
    else:
        excursion = np.abs(np.array(qs) - np.array(qs[0])).max(axis=0)
        print(f"  {label}: joint excursions {np.array2string(excursion, precision=3)}")
    return out


# Responses docs/tasks.md quotes from the original MuJoCo models ([MJ], §1.1 and §2.1): from rest
# at q = 0, the control held for `steps` control steps, the joints `(index, value)` reached.
MJ_RESPONSES = {
    "reacher": ([1.0, 0.0], 1, [(0, 0.0397)], [(0, 3.956)]),
    "pusher": ([2.0, 0.0, 0.0, 0.0], 20, [(0, 0.885), (1, -1.019), (2, -0.269)], []),
}
MJ_RESPONSE_TOLERANCE = 0.01

# Mass matrices docs/tasks.md quotes from the original MuJoCo models at x0 ([MJ]; the door's §3.1,
# order pan, lift, roll, elbow, wrist flex, wrist roll, hinge), rounded to 1e-4.
MJ_MASS = {
    "door": [
        [3.1186, 0.0627, -0.3142, -0.0358, -0.0043, 0.0077, 0.0],
        [0.0627, 1.9057, -0.3937, 0.3531, 0.0543, 0.0036, 0.0],
        [-0.3142, -0.3937, 0.2647, -0.1214, -0.0257, -0.0023, 0.0],
        [-0.0358, 0.3531, -0.1214, 0.1847, 0.0271, 0.0017, 0.0],
        [-0.0043, 0.0543, -0.0257, 0.0271, 0.0535, 0.0005, 0.0],
        [0.0077, 0.0036, -0.0023, 0.0017, 0.0005, 0.0424, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 16.6712],
    ],
}
MJ_MASS_TOLERANCE = 1e-4


def check_documented_mass(model, data, case, qadr, dadr):
    """MuJoCo's mass matrix of the written MJCF at x0 against the one quoted from the original model
    (docs/tasks.md; the first stored configuration is x0), within MJ_MASS_TOLERANCE of its largest
    entry."""
    quoted = np.array(MJ_MASS[case["task"]])
    mujoco.mj_resetData(model, data)
    data.qpos[qadr] = case["mass_matrices"][0]["q"]
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    err = np.abs(full[np.ix_(dadr, dadr)] - quoted).max() / np.abs(quoted).max()
    print(f"  mass matrix at x0 against the quoted one of the original model: max |dM| / max |M| "
          f"= {err:.2e} (tolerance {MJ_MASS_TOLERANCE:.0e}, the quoted rounding)")
    if err > MJ_MASS_TOLERANCE:
        fail(f"{case['task']}: the MJCF's mass matrix is {err:.2e} off the quoted one")


def check_documented_response(model, data, case, qadr, dadr):
    """The written MJCF's response against the value quoted from the original model (within 1 %).

    The quoted values are converged ones, so the check runs with RK4 whatever the integrator (Euler's
    first-order error alone is 10 % on the reacher's single control step, docs/tasks.md §0.6-1).
    """
    ctrl, steps, q_want, qd_want = MJ_RESPONSES[case["task"]]
    integrator = model.opt.integrator
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    data.ctrl[:] = ctrl
    for _ in range(steps * case["substeps"]):
        mujoco.mj_step(model, data)
    model.opt.integrator = integrator
    worst = 0.0
    for values, want in ((data.qpos[qadr], q_want), (data.qvel[dadr], qd_want)):
        for j, w in want:
            worst = max(worst, abs(values[j] - w) / abs(w))
    got = [round(float(data.qpos[qadr][j]), 4) for j, _ in q_want]
    got += [round(float(data.qvel[dadr][j]), 4) for j, _ in qd_want]
    quoted = [w for _, w in q_want] + [w for _, w in qd_want]
    print(f"  response to {ctrl} for {steps} control steps: {got} against the quoted {quoted} "
          f"(worst {100 * worst:.2f} %)")
    if worst > MJ_RESPONSE_TOLERANCE:
        fail(f"{case['task']}: the MJCF's response is {100 * worst:.2f} % off the quoted one")


def dump(value, indent=0):
    """JSON with every list of numbers on one line (small, readable diffs)."""
    pad = " " * indent
    if isinstance(value, dict):
        items = [f'{pad} {json.dumps(k)}: {dump(v, indent + 1).lstrip()}' for k, v in value.items()]
        return pad + "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(value, list) and any(isinstance(v, (list, dict)) for v in value):
        return pad + "[\n" + ",\n".join(dump(v, indent + 1) for v in value) + "\n" + pad + "]"
    return pad + json.dumps(value)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--integrator", choices=["rk4", "euler"], default="rk4")
    parser.add_argument("--out", default=str(ROOT / "crates/tasks/tests/data/mujoco"))
    parser.add_argument("--export", default=str(ROOT / "target/mujoco-export"))
    args = parser.parse_args()
    export = pathlib.Path(args.export)
    subprocess.run(
        ["cargo", "run", "-q", "-p", "tasks", "--example", "export_mjcf", "--", str(export),
         args.integrator],
        cwd=ROOT,
        check=True,
    )
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"MuJoCo {mujoco.__version__}, integrator {args.integrator}")
    cases = sorted(export.glob("*.json"))
    if not cases:
        fail(f"the exporter wrote nothing to {export}")
    for path in cases:
        case = json.loads(path.read_text())
        mjcf = case["mjcf"]
        model = mujoco.MjModel.from_xml_string(mjcf)
        data = mujoco.MjData(model)
        if model.opt.timestep != case["timestep"]:
            fail(f"{path.name}: timestep {model.opt.timestep} != {case['timestep']}")
        qadr, dadr = joint_addresses(model, case["joints"])
        err = mass_matrix_error(model, data, case, qadr, dadr)
        print(f"{path.stem}: mass matrix max relative error {err:.2e} "
              f"({len(case['mass_matrices'])} configurations)")
        if err > MASS_TOLERANCE:
            fail(f"{path.stem}: MuJoCo's mass matrix differs from ours by {err:.2e}")
        if not case["sequences"]:
            continue  # a mass-matrix check only (physics' conformance scenes)
        if case["condition"] == 0 and case["task"] in MJ_RESPONSES:
            check_documented_response(model, data, case, qadr, dadr)
        if case["condition"] == 0 and case["task"] in MJ_MASS:
            check_documented_mass(model, data, case, qadr, dadr)
        sequences = [replay(model, data, case, s, qadr, dadr) for s in case["sequences"]]
        result = {
            "mujoco_version": mujoco.__version__,
            "integrator": case["integrator"],
            "timestep": case["timestep"],
            "substeps": case["substeps"],
            "mjcf_sha256": hashlib.sha256(mjcf.encode("utf-8")).hexdigest(),
            "task": case["task"],
            "condition": case["condition"],
            "joints": case["joints"],
            "mass_matrix_max_rel_error": sig(err, 3),
            "sequences": sequences,
        }
        (out / path.name).write_text(dump(result) + "\n")
    written = sum(1 for path in cases if json.loads(path.read_text())["sequences"])
    print(f"wrote {written} files to {out}")


if __name__ == "__main__":
    main()
