"""The main job on the default plant (``make demo``): design -> generate -> build ->
verify -> simulate with the compiled controller, printing what each stage measured."""
from __future__ import annotations

import os
import subprocess
from typing import Callable

from ..toolchain.build import build_controller
from ..design.build import build_design
from ..pipeline import generate
from ..design.summary import design_summary
from ..certify.verify import verify
from ..certify.certificate import schedule_text


def run_demo(out_root: str = "demo", plant: str = "amb_cone", say: Callable = print) -> bool:
    """Run the main job; returns True when every check passed."""
    design = build_design(plant, {})
    say(design_summary(design))
    with open("design.json", "w", encoding="utf-8") as fh:
        fh.write(design.to_json())
    say("wrote design.json")
    out_dir = os.path.join(out_root, design.name)
    _, cert = generate(plant, {}, out_dir)
    c = cert.data
    say(f"\ngenerated {out_dir}: QP certified on {c['instances']} instances "
        f"({100 * c['active_fraction']:.0f} % with active constraints)")
    for prec in ("double", "float"):
        p = c[prec]
        say(f"  {prec}: {c['method']}, {schedule_text(p)}, "
            f"max |du0| = {p['max_du0']:.3g} A "
            f"(tolerance {p['tol_du0']:g}), max violation = {p['max_violation']:.3g} A")
    for prec in ("double", "float"):
        b = build_controller(out_dir, prec)
        say(f"built {b.library.static_lib} (strict flags; imports {', '.join(b.imports)})")
    trace = subprocess.run([os.path.join(out_dir, "build", "double", "example")],
                           capture_output=True, text=True, check=True).stdout.strip().splitlines()
    say("example_main (compiled controller + generated plant): " + trace[-1])
    rep = verify(out_dir)
    cl = rep["closed_loop"]
    say(f"verify: double {rep['double']['max_du0']:.3g} A, float "
        f"{rep['float']['max_du0']:.3g} A on {rep['double']['instances']} instances; "
        f"closed loop (nonlinear plant, lift-up + impacts + noise, compiled C vs Python): "
        f"max |du| = {cl['max_du']:.3g} A, max |dx| = {cl['max_dx']:.3g} m, coil currents "
        f"in [{cl['coil_min_A']:.3f}, {cl['coil_max_A']:.3f}] A")
    from ..sim.scenarios import run
    res = run("cone-liftup", {"alpha": design.options.weights.alpha}, out_dir, quick=True)
    m = res.metrics
    say(f"simulate cone-liftup --c {out_dir} (seed Fig. 4.6, shortened): final offset "
        f"{m['final_offset_um']:.3g} um, settled in {m['settle_s']:.3g} s, coil currents in "
        f"[{m['coil_min_A']:.3g}, {m['coil_max_A']:.4g}] A, weight estimate error "
        f"{m['weight_est_err_pct']:.2g} %")
    ok = bool(rep["ok"]) and all(c.holds for c in res.claims)
    say("demo " + ("passed" if ok else "FAILED"))
    return ok
