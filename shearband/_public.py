"""The names of the Python interface, listed once: :mod:`shearband.api` defines them and the
package exports them (imported on first use, so that ``import shearband`` stays light)."""

API: tuple[str, ...] = (
    "ArgumentError",
    "Case",
    "FitResult",
    "LinearPrediction",
    "Run",
    "SteadyStates",
    "case_from_dict",
    "fit",
    "linear_prediction",
    "load_case",
    "load_sweep",
    "run_case",
    "run_sweep",
    "steady_state",
    "yield_stress",
)
