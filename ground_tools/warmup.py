"""numba's cache of the control kernels: is it cold, say so before compiling, warm it.

A first run compiles the plant, the laws and the study loop (about 10 s on a quiet machine,
more on a busy one) and would sit silent meanwhile; :func:`notice_if_cold` prints one line on
stderr first when the cache looks cold. The look is cheap (no numba, no numpy imported): the
cache index of a few sentinel kernels exists and is newer than its source, in the folder numba
would use (``NUMBA_CACHE_DIR``, else ``__pycache__`` beside the source, else the user's cache).
It is a heuristic: a kernel whose index is stale for another reason still compiles silently.

``python -m ground_tools.warmup`` compiles them all once (``make`` runs it after installing).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TextIO

NOTICE = "compiling the control kernels, once, ~10 s (numba caches them for the next run)"
_ROOT = Path(__file__).resolve().parents[1]
#: (source file, qualified name) of kernels compiled by every study and lockstep run.
SENTINELS = (
    ("controller_service/controller.py", "controller.controller_step"),
    ("auv_core/kernels.py", "kernels.plant_step"),
    ("ground_tools/study_loop.py", "study_loop._advance"),
    ("ground_tools/metrics.py", "metrics.accumulate"),
)


def _cache_dirs(source: Path) -> list[Path]:
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return [Path(given)]
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    return [source.parent / "__pycache__", user]


def _indexed(source: Path, qualname: str) -> bool:
    tag = f"py{sys.version_info.major}{sys.version_info.minor}.nbi"
    try:
        stamp = source.stat().st_mtime
    except OSError:
        return False
    for folder in _cache_dirs(source):
        if not folder.is_dir():
            continue
        in_tree = folder.name == "__pycache__" and folder.parent == source.parent
        hits = (
            folder.glob(f"{qualname}-*.{tag}") if in_tree else folder.rglob(f"{qualname}-*.{tag}")
        )
        for index in hits:
            try:
                if index.stat().st_mtime >= stamp:
                    return True
            except OSError:
                continue
    return False


def kernels_cold() -> bool:
    """True when a sentinel kernel has no cache index newer than its source."""
    return not all(_indexed(_ROOT / path, name) for path, name in SENTINELS)


def notice_if_cold(stream: TextIO | None = None) -> bool:
    """Print :data:`NOTICE` on ``stream`` (stderr) when the cache looks cold; say whether."""
    if not kernels_cold():
        return False
    out = sys.stderr if stream is None else stream
    out.write(f"{NOTICE}\n")
    out.flush()
    return True


def warm() -> None:
    """Compile every kernel a study or a lockstep node runs: a few periods of each method in
    the step-by-step loop and in the study loop."""
    from auv_core.trajectories import scenario_reference
    from auv_core.vehicle import load_vehicle_params
    from controller_service.controller import make_controller
    from controller_service.gains import METHODS, load_gains
    from controller_service.nominal import load_nominal_model
    from ground_tools.closed_loop import run_closed_loop
    from ground_tools.studies import StudySpec, run_one
    from vehicle_sim import plant
    from vehicle_sim.disturbances import make_disturbance

    vehicle, gains, model = load_vehicle_params(), load_gains(), load_nominal_model()
    for method in METHODS:
        spec = StudySpec(2, (method,), 0.05, 0.01, 1, window_s=0.0)
        run_one(spec, method, 1, record=True, plant_params=vehicle, gains=gains, model=model)
        law = make_controller(method=method, gains=gains, model=model, dt=0.01)
        run_closed_loop(
            plant_params=vehicle,
            controller=law,
            reference=scenario_reference(2),
            duration=0.05,
            dt=0.01,
            initial_state=plant.initial_state(),
            disturbance=make_disturbance("scenario2"),
        )


def main() -> int:
    cold = notice_if_cold()
    warm()
    print("the control kernels are compiled and cached" if cold else "the cache was warm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
