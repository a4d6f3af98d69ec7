"""rattlejax: a differentiable, batched simulator of the rattleback (celt) in JAX.

Implements Nanda, Singla & Karami, "Energy harvesting using a Rattleback: Theoretical
analysis and simulations of spin resonance", J. Sound Vib. 369 (2016) 195-208 (arXiv:
"Spontaneous spinning of a rattleback placed on vibrating platform"), with its errata
corrected.

**float64.** Importing rattlejax turns on JAX's 64-bit mode (`jax_enable_x64`): through
the `JAX_ENABLE_X64` environment variable when jax is not imported yet, through
`jax.config.update` otherwise. Set the environment variable `RATTLEJAX_DISABLE_X64=1`
before the import to leave JAX's setting alone; float32 is not supported (adaptive steps
fail and gradients turn NaN at the tolerances used here), and a warning says so.

**All cores.** rattlejax asks JAX for one CPU device per core, over which the lane runner
shards every batch: through `JAX_NUM_CPU_DEVICES` when jax is not imported yet, through
`jax.config.update("jax_num_cpu_devices", n)` when it is, so `import jax, rattlejax` and
`import rattlejax, jax` give the same devices. Only a process in which JAX has already run a
computation keeps the devices it has. Set `RATTLEJAX_CPU_DEVICES=1` to keep JAX's single
CPU device (or N for N devices); an explicit `JAX_NUM_CPU_DEVICES` or `jax_num_cpu_devices`
wins.

The public names below are loaded on first use, so `import rattlejax` (and the command
line's `--help`) does not import jax until a name that needs it is touched.
"""

from __future__ import annotations

import importlib as _importlib
import os as _os
import sys as _sys
import typing as _typing
import warnings as _warnings

from ._version import __version__ as __version__


def _enable_x64() -> None:
    if _os.environ.get("RATTLEJAX_DISABLE_X64", "").strip().lower() in ("1", "true", "yes", "on"):
        _warnings.warn(
            "RATTLEJAX_DISABLE_X64 is set: rattlejax leaves jax_enable_x64 as it is; float32 is not "
            "supported (solver steps fail and gradients turn NaN at rattlejax's tolerances)",
            UserWarning,
            stacklevel=3,
        )
        return
    if "jax" in _sys.modules:
        _sys.modules["jax"].config.update("jax_enable_x64", True)
        return
    old = _os.environ.get("JAX_ENABLE_X64")
    if old is not None and old.strip().lower() in ("0", "false", "no", "off"):
        _warnings.warn(
            f"JAX_ENABLE_X64={old} is overridden: rattlejax needs float64; set RATTLEJAX_DISABLE_X64=1 "
            "to keep float32 (not supported)",
            UserWarning,
            stacklevel=3,
        )
    _os.environ["JAX_ENABLE_X64"] = "1"


_enable_x64()


def _all_cpu_cores() -> None:
    """One JAX CPU device per core, so that batches use every core (the lane runner shards
    chunks over devices), whether jax was imported first or not: through
    `JAX_NUM_CPU_DEVICES` before jax is imported, through `jax.config` after it, as long as
    JAX has not run a computation yet (its device count is fixed from then on, and stays).
    Never over the user's choice: `RATTLEJAX_CPU_DEVICES=N` sets the count (1: leave JAX's
    default of one device), and an explicit `JAX_NUM_CPU_DEVICES`, `jax_num_cpu_devices` or
    `--xla_force_host_platform_device_count` wins."""
    if "JAX_NUM_CPU_DEVICES" in _os.environ:
        return
    if "xla_force_host_platform_device_count" in _os.environ.get("XLA_FLAGS", ""):
        return
    jax = _sys.modules.get("jax")
    if jax is not None and getattr(jax.config, "jax_num_cpu_devices", -1) != -1:
        return  # set by the user
    want = _os.environ.get("RATTLEJAX_CPU_DEVICES", "").strip()
    try:
        n = (
            int(want)
            if want
            else (len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else _os.cpu_count())
        )
    except ValueError:
        raise ValueError(f"RATTLEJAX_CPU_DEVICES must be a positive integer, got {want!r}") from None
    if not n or n <= 1:
        return
    if jax is None:
        _os.environ["JAX_NUM_CPU_DEVICES"] = str(n)
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except (RuntimeError, AttributeError):  # JAX has run a computation: its devices are fixed
        pass


_all_cpu_cores()

# Public name -> private module that defines it ("module:attribute" where the public name
# differs from the one in the module). Grouped by layer, as in the reference docs.
_EXPORTS: dict[str, str] = {
    # --- model: the body, the forces, one trajectory ---
    "Rattleback": "_body",
    "AbstractDissipation": "_dissipation",
    "Dissipations": "_dissipation",
    "QuadraticDrag": "_dissipation",
    "SpinLoad": "_dissipation",
    "ViscousTorque": "_dissipation",
    "paper_drag": "_dissipation",
    "ContactForce": "_dynamics",
    "AbstractContact": "_contact_law",
    "CoulombContact": "_contact_law",
    "RollingContact": "_contact_law",
    "ContactSolution": "_contact",
    "contact_state": "_contact",
    "CONTACT_MODES": "_contact:MODES",
    "Model": "_dynamics",
    "com_height": "_dynamics",
    "contact_force": "_dynamics",
    "contact_vector": "_dynamics",
    "dissipated_power": "_dynamics",
    "energy": "_dynamics",
    "injected_power": "_dynamics",
    "spin_rate": "_dynamics",
    "vector_field": "_dynamics",
    "AbstractExcitation": "_excitation",
    "Sinusoid": "_excitation",
    "MultiTone": "_waveforms",
    "PeriodicWave": "_waveforms",
    "RandomVibration": "_waveforms",
    "RecordedAccel": "_waveforms",
    "read_accel_csv": "_waveforms",
    "PAPER_DELTA": "_presets",
    "PRESETS": "_presets",
    "get_preset": "_presets",
    "UnstableUprightWarning": "_validate",
    "check_body": "_validate",
    "Solution": "_simulate",
    "simulate": "_simulate",
    "upright_state": "_simulate",
    "G": "_constants",
    "PAPER_TILT": "_constants",
    "integrate": "_integrate",
    "Adaptive": "_integrate",
    "Fixed": "_integrate",
    "Extrema": "_integrate",
    "WindowMean": "_integrate",
    "Outcome": "_integrate",
    "LaneStatus": "_integrate",
    "FIXED_METHODS": "_integrate",
    "default_dtmax": "_integrate",
    "AttitudeSolution": "_attitude",
    "attitude_state": "_attitude",
    "attitude_vector_field": "_attitude",
    "bounding_radius": "_attitude",
    "footprint_radius": "_attitude",
    "ground_track_report": "_attitude",
    "heading_angle": "_attitude",
    "simulate_attitude": "_attitude",
    # --- analysis: linearisation, spectra, parameter identification ---
    "Modes": "_linear",
    "characteristic_eigenvalues": "_linear",
    "jacobian": "_linear",
    "jacobian_analytic": "_linear",
    "mode_frequencies": "_linear",
    "modes": "_linear",
    "predicted_resonance_hz": "_linear",
    "rest_eigenvalues": "_linear",
    "upright_spin_state": "_linear",
    "Peaks": "_spectrum",
    "Spectrum": "_spectrum",
    "amplitude_spectrum": "_spectrum",
    "find_peaks": "_spectrum",
    "rate_spectra": "_spectrum",
    "IDENTIFY_PARAMETERS": "_identify:PARAMETER_NAMES",
    "INERTIA_MODELS": "_identify",
    "Identification": "_identify",
    "Observation": "_identify",
    "body_from_parameters": "_identify",
    "eigenvalue_observation": "_identify:eigenvalue",
    "identify": "_identify",
    "printed": "_identify",
    "table_observation": "_identify:table",
    "identify_motion": "_identify_motion",
    "MotionFit": "_identify_motion",
    "drag_coefficients": "_identify_motion",
    "default_segment": "_identify_motion",
    "plot_motion_fit": "_identify_motion",
    "MOTION_VARIABLES": "_motion_record",
    "read_motion_record": "_motion_record",
    "write_motion_record": "_motion_record",
    # --- batch: frequency sweeps over many lanes ---
    "STATUS_MEANINGS": "_integrate",
    "run_lanes": "_batch.runner",
    "LaneFailure": "_batch.runner",
    "sweep": "_sweep",
    "method_for_tol": "_stepping",
    "STEPPING_DEFAULTS": "_stepping",
    "Accuracy": "_accuracy",
    "ACCURACY_MEANINGS": "_accuracy",
    # --- design: inverse design of a body for a target resonance ---
    "DesignConstraints": "_design",
    "DesignResult": "_design",
    "LinearDesign": "_design",
    "PeakDesign": "_design",
    "Verification": "_design",
    "design_for_resonance": "_design",
    "peak_estimate": "_design",
    "refine_simulated_peak": "_design",
    "resonance_width": "_design",
    "verification_sweep": "_design",
    "width_estimate": "_design",
    # --- applications: energy harvesting, vibration-frequency sensing ---
    "HarvestResult": "_harvest",
    "OptimalLoad": "_harvest",
    "coil_load": "_harvest",
    "harvest": "_harvest",
    "harvest_dataset": "_harvest",
    "harvested_power": "_harvest",
    "optimal_load": "_harvest",
    "HarvesterDesign": "_harvest_design",
    "design_harvester": "_harvest_design",
    "FrequencyEstimate": "_sensor",
    "SensorArray": "_sensor",
    "array_response": "_sensor",
    "calibrate_bias": "_sensor",
    "characterise_sensor": "_sensor",
    "design_sensor_array": "_sensor",
    "estimate_frequency": "_sensor",
    "read_sensor_array": "_sensor",
    "scaled_body": "_sensor",
    "sensor_array_from_bodies": "_sensor",
    "sensor_baseline_spins": "_sensor",
    # --- I/O: files, tables, plots and animations ---
    "body_from_dict": "_bodyio",
    "body_to_dict": "_bodyio",
    "load_body": "_bodyio",
    "save_body": "_bodyio",
    "solution_table": "_timeseries",
    "write_solution_table": "_timeseries:write_table",
    "plot_solution_table": "_timeseries:plot_run",
    "animate": "_animate",
    "film_strip": "_animate",
    "frame_times": "_animate",
}

__all__ = list(_EXPORTS)  # pyright: ignore[reportUnsupportedDunderAll]


def __getattr__(name: str):
    try:
        target = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'rattlejax' has no attribute {name!r}") from None
    module, _, attr = target.partition(":")
    value = getattr(_importlib.import_module(f"{__name__}.{module}"), attr or name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if _typing.TYPE_CHECKING:
    # The same names, imported eagerly, for type checkers and documentation tools.
    # --- model ---
    # --- I/O ---
    # --- batch ---
    from ._accuracy import ACCURACY_MEANINGS as ACCURACY_MEANINGS
    from ._accuracy import Accuracy as Accuracy
    from ._animate import animate as animate
    from ._animate import film_strip as film_strip
    from ._animate import frame_times as frame_times
    from ._attitude import AttitudeSolution as AttitudeSolution
    from ._attitude import attitude_state as attitude_state
    from ._attitude import attitude_vector_field as attitude_vector_field
    from ._attitude import bounding_radius as bounding_radius
    from ._attitude import footprint_radius as footprint_radius
    from ._attitude import ground_track_report as ground_track_report
    from ._attitude import heading_angle as heading_angle
    from ._attitude import simulate_attitude as simulate_attitude
    from ._batch.runner import LaneFailure as LaneFailure
    from ._batch.runner import run_lanes as run_lanes
    from ._body import Rattleback as Rattleback
    from ._bodyio import body_from_dict as body_from_dict
    from ._bodyio import body_to_dict as body_to_dict
    from ._bodyio import load_body as load_body
    from ._bodyio import save_body as save_body
    from ._constants import PAPER_TILT as PAPER_TILT
    from ._constants import G as G
    from ._contact import MODES as CONTACT_MODES
    from ._contact import ContactSolution as ContactSolution
    from ._contact import contact_state as contact_state
    from ._contact_law import AbstractContact as AbstractContact
    from ._contact_law import CoulombContact as CoulombContact
    from ._contact_law import RollingContact as RollingContact

    # --- design ---
    from ._design import DesignConstraints as DesignConstraints
    from ._design import DesignResult as DesignResult
    from ._design import LinearDesign as LinearDesign
    from ._design import PeakDesign as PeakDesign
    from ._design import Verification as Verification
    from ._design import design_for_resonance as design_for_resonance
    from ._design import peak_estimate as peak_estimate
    from ._design import refine_simulated_peak as refine_simulated_peak
    from ._design import resonance_width as resonance_width
    from ._design import verification_sweep as verification_sweep
    from ._design import width_estimate as width_estimate
    from ._dissipation import AbstractDissipation as AbstractDissipation
    from ._dissipation import Dissipations as Dissipations
    from ._dissipation import QuadraticDrag as QuadraticDrag
    from ._dissipation import SpinLoad as SpinLoad
    from ._dissipation import ViscousTorque as ViscousTorque
    from ._dissipation import paper_drag as paper_drag
    from ._dynamics import ContactForce as ContactForce
    from ._dynamics import Model as Model
    from ._dynamics import com_height as com_height
    from ._dynamics import contact_force as contact_force
    from ._dynamics import contact_vector as contact_vector
    from ._dynamics import dissipated_power as dissipated_power
    from ._dynamics import energy as energy
    from ._dynamics import injected_power as injected_power
    from ._dynamics import spin_rate as spin_rate
    from ._dynamics import vector_field as vector_field
    from ._excitation import AbstractExcitation as AbstractExcitation
    from ._excitation import Sinusoid as Sinusoid

    # --- applications ---
    from ._harvest import HarvestResult as HarvestResult
    from ._harvest import OptimalLoad as OptimalLoad
    from ._harvest import coil_load as coil_load
    from ._harvest import harvest as harvest
    from ._harvest import harvest_dataset as harvest_dataset
    from ._harvest import harvested_power as harvested_power
    from ._harvest import optimal_load as optimal_load
    from ._harvest_design import HarvesterDesign as HarvesterDesign
    from ._harvest_design import design_harvester as design_harvester

    # --- analysis ---
    from ._identify import INERTIA_MODELS as INERTIA_MODELS
    from ._identify import PARAMETER_NAMES as IDENTIFY_PARAMETERS
    from ._identify import Identification as Identification
    from ._identify import Observation as Observation
    from ._identify import body_from_parameters as body_from_parameters
    from ._identify import eigenvalue as eigenvalue_observation
    from ._identify import identify as identify
    from ._identify import printed as printed
    from ._identify import table as table_observation
    from ._identify_motion import MotionFit as MotionFit
    from ._identify_motion import default_segment as default_segment
    from ._identify_motion import drag_coefficients as drag_coefficients
    from ._identify_motion import identify_motion as identify_motion
    from ._identify_motion import plot_motion_fit as plot_motion_fit
    from ._integrate import FIXED_METHODS as FIXED_METHODS
    from ._integrate import STATUS_MEANINGS as STATUS_MEANINGS
    from ._integrate import Adaptive as Adaptive
    from ._integrate import Extrema as Extrema
    from ._integrate import Fixed as Fixed
    from ._integrate import LaneStatus as LaneStatus
    from ._integrate import Outcome as Outcome
    from ._integrate import WindowMean as WindowMean
    from ._integrate import default_dtmax as default_dtmax
    from ._integrate import integrate as integrate
    from ._linear import Modes as Modes
    from ._linear import characteristic_eigenvalues as characteristic_eigenvalues
    from ._linear import jacobian as jacobian
    from ._linear import jacobian_analytic as jacobian_analytic
    from ._linear import mode_frequencies as mode_frequencies
    from ._linear import modes as modes
    from ._linear import predicted_resonance_hz as predicted_resonance_hz
    from ._linear import rest_eigenvalues as rest_eigenvalues
    from ._linear import upright_spin_state as upright_spin_state
    from ._motion_record import MOTION_VARIABLES as MOTION_VARIABLES
    from ._motion_record import read_motion_record as read_motion_record
    from ._motion_record import write_motion_record as write_motion_record
    from ._presets import PAPER_DELTA as PAPER_DELTA
    from ._presets import PRESETS as PRESETS
    from ._presets import get_preset as get_preset
    from ._sensor import FrequencyEstimate as FrequencyEstimate
    from ._sensor import SensorArray as SensorArray
    from ._sensor import array_response as array_response
    from ._sensor import calibrate_bias as calibrate_bias
    from ._sensor import characterise_sensor as characterise_sensor
    from ._sensor import design_sensor_array as design_sensor_array
    from ._sensor import estimate_frequency as estimate_frequency
    from ._sensor import read_sensor_array as read_sensor_array
    from ._sensor import scaled_body as scaled_body
    from ._sensor import sensor_array_from_bodies as sensor_array_from_bodies
    from ._sensor import sensor_baseline_spins as sensor_baseline_spins
    from ._simulate import Solution as Solution
    from ._simulate import simulate as simulate
    from ._simulate import upright_state as upright_state
    from ._spectrum import Peaks as Peaks
    from ._spectrum import Spectrum as Spectrum
    from ._spectrum import amplitude_spectrum as amplitude_spectrum
    from ._spectrum import find_peaks as find_peaks
    from ._spectrum import rate_spectra as rate_spectra
    from ._stepping import STEPPING_DEFAULTS as STEPPING_DEFAULTS
    from ._stepping import method_for_tol as method_for_tol
    from ._sweep import sweep as sweep
    from ._timeseries import plot_run as plot_solution_table
    from ._timeseries import solution_table as solution_table
    from ._timeseries import write_table as write_solution_table
    from ._validate import UnstableUprightWarning as UnstableUprightWarning
    from ._validate import check_body as check_body
    from ._waveforms import MultiTone as MultiTone
    from ._waveforms import PeriodicWave as PeriodicWave
    from ._waveforms import RandomVibration as RandomVibration
    from ._waveforms import RecordedAccel as RecordedAccel
    from ._waveforms import read_accel_csv as read_accel_csv
