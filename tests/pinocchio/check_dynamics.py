"""Checks nullstiff's dynamics against Pinocchio's on the same URDF.

Usage: python check_dynamics.py CASES.json
CASES.json (written by tests/tests/dynamics.rs): {"urdf", "tip_link", "joint_names", "gravity_m_s2",
"cases": [{"q", "qd", "qdd", "tcp_position_m", "mass_matrix", "nonlinear_effects", "gravity_torques",
"gravity_stiffness", "inverse_dynamics"}]}. Prints the largest relative error of each quantity and
exits 1 when one exceeds the tolerance.
"""

import json
import sys

import numpy as np
import pinocchio as pin

TOLERANCE = 1e-9


def main() -> int:
    spec = json.load(open(sys.argv[1]))
    model = pin.buildModelFromUrdf(spec["urdf"])
    names = list(model.names)[1:]
    if names != spec["joint_names"]:
        print(f"joint order differs: pinocchio {names}, nullstiff {spec['joint_names']}")
        return 1
    model.gravity.linear = np.array(spec["gravity_m_s2"])
    data = model.createData()
    tip = model.getFrameId(spec["tip_link"])
    worst = {}
    for case in spec["cases"]:
        q, qd, qdd = (np.array(case[k]) for k in ("q", "qd", "qdd"))
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        pin.framesForwardKinematics(model, data, q)
        theirs = {
            "tcp_position_m": data.oMf[tip].translation,
            "mass_matrix": mass,
            "nonlinear_effects": pin.nonLinearEffects(model, data, q, qd),
            "gravity_torques": pin.computeGeneralizedGravity(model, data, q),
            "gravity_stiffness": pin.computeGeneralizedGravityDerivatives(model, data, q),
            "inverse_dynamics": pin.rnea(model, data, q, qd, qdd),
        }
        for key, expected in theirs.items():
            ours = np.array(case[key])
            scale = max(np.abs(expected).max(), 1e-12)
            worst[key] = max(worst.get(key, 0.0), float(np.abs(ours - expected).max() / scale))
    failed = False
    for key, err in worst.items():
        status = "ok" if err <= TOLERANCE else "FAILED"
        failed |= err > TOLERANCE
        print(f"{key}: largest error {err:.2e} of the largest value ({status})")
    print(f"{len(spec['cases'])} postures, pinocchio {pin.__version__}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
