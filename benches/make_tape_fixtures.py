"""Write the casadi instruction lists of the built-in models' casadi twins as JSON.

The Rust tests and the criterion bench of the tape (``tests/tape.rs``, ``benches/tape.rs``)
read these files, so that they run without Python; regenerate them after changing
``fimrs.casadi_models``:

    python benches/make_tape_fixtures.py
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca

import fimrs
from fimrs.casadi_models import casadi_dynamics
from fimrs.tape import _op_names

OUT = Path(__file__).resolve().parent / "data"

MODELS = {
    "rigid_body6_inertial": fimrs.RigidBody6(force_frame="inertial"),
    "rigid_body6_body": fimrs.RigidBody6(force_frame="body"),
    "planar3": fimrs.Planar3(),
}


def instructions(f: ca.Function) -> list[list]:
    """``[op, inputs, outputs, constant]`` per instruction."""
    names = _op_names(ca)
    out = []
    for k in range(f.n_instructions()):
        code = f.instruction_id(k)
        const = float(f.instruction_constant(k)) if code == ca.OP_CONST else 0.0
        out.append(
            [names[code], list(f.instruction_input(k)), list(f.instruction_output(k)), const]
        )
    return out


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name, model in MODELS.items():
        f = casadi_dynamics(model)
        data = {
            "model": name,
            "sizes": [model.nx, model.nu, model.ntheta],
            "n_out": model.nx,
            "instructions": instructions(f),
        }
        path = OUT / f"{name}.tape.json"
        path.write_text(json.dumps(data) + "\n", encoding="utf-8")
        print(f"wrote {path} ({len(data['instructions'])} instructions)")


if __name__ == "__main__":
    main()
