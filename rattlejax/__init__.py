"""rattlejax: a differentiable, batched simulator of the rattleback (celt) in JAX.

Implements Nanda, Singla & Karami, "Spontaneous spinning of a rattleback placed on
vibrating platform" (J. Sound Vib. 369 (2016) 195-208), with its errata corrected.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from importlib.metadata import PackageNotFoundError as _PNF, version as _version

try:
    __version__ = _version("rattlejax")
except _PNF:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0"

from ._body import Rattleback as Rattleback
from ._dissipation import (
    AbstractDissipation as AbstractDissipation,
    Dissipations as Dissipations,
    QuadraticDrag as QuadraticDrag,
    SpinLoad as SpinLoad,
    ViscousTorque as ViscousTorque,
    paper_drag as paper_drag,
)
from ._dynamics import (
    ContactForce as ContactForce,
    Model as Model,
    com_height as com_height,
    contact_force as contact_force,
    contact_vector as contact_vector,
    dissipated_power as dissipated_power,
    energy as energy,
    injected_power as injected_power,
    spin_rate as spin_rate,
    vector_field as vector_field,
)
from ._excitation import AbstractExcitation as AbstractExcitation, Sinusoid as Sinusoid
from ._presets import PAPER_DELTA as PAPER_DELTA, PRESETS as PRESETS, get_preset as get_preset
from ._simulate import Solution as Solution, simulate as simulate, upright_state as upright_state
from ._validate import UnstableUprightWarning as UnstableUprightWarning, check_body as check_body
from ._linear import (
    jacobian as jacobian,
    jacobian_analytic as jacobian_analytic,
    mode_frequencies as mode_frequencies,
    predicted_resonance_hz as predicted_resonance_hz,
    rest_eigenvalues as rest_eigenvalues,
)

# --- linear analysis exports (issue 3) ---
from ._linear import (
    Modes as Modes,
    characteristic_eigenvalues as characteristic_eigenvalues,
    modes as modes,
    upright_spin_state as upright_spin_state,
)
from ._spectrum import (
    Peaks as Peaks,
    Spectrum as Spectrum,
    amplitude_spectrum as amplitude_spectrum,
    find_peaks as find_peaks,
    rate_spectra as rate_spectra,
)
from ._identify import (
    Identification as Identification,
    Observation as Observation,
    body_from_parameters as body_from_parameters,
    eigenvalue as eigenvalue_observation,
    identify as identify,
    printed as printed,
    table as table_observation,
)
# --- sweep exports (issue 4) ---
from ._sweep import STATUS_MEANINGS as STATUS_MEANINGS, sweep as sweep
# --- design exports (issue 5) ---
from ._design import (
    DesignConstraints as DesignConstraints,
    DesignResult as DesignResult,
    PeakDesign as PeakDesign,
    Verification as Verification,
    design_for_resonance as design_for_resonance,
    peak_estimate as peak_estimate,
    refine_simulated_peak as refine_simulated_peak,
    verification_sweep as verification_sweep,
    width_estimate as width_estimate,
    resonance_width as resonance_width,
)
# --- applications exports (issue 6) ---
from ._waveforms import (
    MultiTone as MultiTone,
    PeriodicWave as PeriodicWave,
    RandomVibration as RandomVibration,
    RecordedAccel as RecordedAccel,
    read_accel_csv as read_accel_csv,
)
from ._harvest import (
    HarvestResult as HarvestResult,
    OptimalLoad as OptimalLoad,
    coil_load as coil_load,
    harvest as harvest,
    harvest_dataset as harvest_dataset,
    harvested_power as harvested_power,
    optimal_load as optimal_load,
)
from ._sensor import (
    FrequencyEstimate as FrequencyEstimate,
    SensorArray as SensorArray,
    array_response as array_response,
    calibrate_bias as calibrate_bias,
    characterise_sensor as characterise_sensor,
    design_sensor_array as design_sensor_array,
    estimate_frequency as estimate_frequency,
    read_sensor_array as read_sensor_array,
    scaled_body as scaled_body,
    sensor_array_from_bodies as sensor_array_from_bodies,
    sensor_baseline_spins as sensor_baseline_spins,
)
# --- attitude/animation exports (issue 7) ---
from ._attitude import (
    AttitudeSolution as AttitudeSolution,
    attitude_state as attitude_state,
    attitude_vector_field as attitude_vector_field,
    bounding_radius as bounding_radius,
    footprint_radius as footprint_radius,
    ground_track_report as ground_track_report,
    heading_angle as heading_angle,
    simulate_attitude as simulate_attitude,
)
from ._animate import animate as animate, film_strip as film_strip, frame_times as frame_times
