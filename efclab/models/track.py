"""Track inputs: irregularity spectra, random and measured irregularities, the sinusoid and speed profiles.

Conventions (SI): distance s along the track in m, wavenumber Omega in rad/m, one-sided spatial PSDs
S(Omega) in m^2/(rad/m) with variance = integral of S over Omega. Alignment is the lateral position of the
track centre line (m, positive left); cross-level is the left rail's height minus the right rail's (m).

Spectra with their published constants:

- German (ORE B176 "low"/"high" interference), Omega_c = 0.8246, Omega_r = 0.0206, Omega_s = 0.4380 rad/m::

      S_a = A_a Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))                 alignment, m^2/(rad/m)
      S_v = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))                 vertical, m^2/(rad/m)
      S_phi = (A_v/b^2) Omega_c^2 Omega^2 / ((Omega^2+Omega_r^2)(Omega^2+Omega_c^2)(Omega^2+Omega_s^2))
                                                                   cross-level angle, rad^2/(rad/m), b = 0.75 m

  A_a = 2.119e-7 / 6.125e-7 m*rad, A_v = 4.032e-7 / 10.80e-7 m*rad (low / high). The cross-level height
  difference is 2*b*phi, so its PSD is 4 b^2 S_phi.
- US FRA classes 1-6, k = 0.25, Omega_c = 0.8245 rad/m, A and Omega_s per class (A in cm^2*rad/m, S in
  cm^2/(rad/m), converted here to m)::

      S_a = k A_a Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))
      S_v = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))
      S_c = 4 k A_v Omega_c^2 / ((Omega^2 + Omega_c^2)(Omega^2 + Omega_s^2))            cross-level (height)

- Chinese TB/T 3352: not included. Its fitted power-law constants could not be checked against the standard's
  text here, and unverified constants would be worse than none; :func:`spectrum` says so.

Synthesis is harmonic superposition on the FFT grid of the track length (inverse FFT), amplitudes
sqrt(2 S(Omega_k) dOmega) and phases uniform from an explicit ``numpy.random.Generator``: the sample variance of a
realisation is exactly sum_k S(Omega_k) dOmega, the Riemann sum of the PSD's integral over the band.

Measured irregularity CSV (one header row, units in the names, comma separated)::

    distance_m,alignment_mm,cross_level_mm
    0.0,0.12,-0.30
    0.25,0.15,-0.28

``distance_m`` strictly increasing; alignment and cross-level each in ``_m`` or ``_mm``; further columns are
ignored. Bad input raises InputError naming the file, row and column.
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.fileio import parse_number

GERMAN_LEVELS = ("low", "high")
FRA_CLASSES = (1, 2, 3, 4, 5, 6)
# |alignment| or |cross-level| above this is not a track irregularity (likely mm labelled as m)
_PLAUSIBLE_IRREGULARITY_M = 0.1


# --------------------------------------------------------------------------------------------------------------
# Spectra


class IrregularitySpectrum(ABC):
    """One-sided spatial PSDs of alignment and cross-level, m^2/(rad/m), as functions of Omega in rad/m."""

    name: str

    @abstractmethod
    def alignment_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        """Alignment PSD, m^2/(rad/m)."""

    @abstractmethod
    def cross_level_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        """Cross-level (height difference of the rails) PSD, m^2/(rad/m)."""

    @abstractmethod
    def vertical_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        """Vertical profile PSD, m^2/(rad/m) (not an input of the lateral models; for reference)."""


@dataclass(frozen=True)
class GermanSpectrum(IrregularitySpectrum):
    """German track spectrum, low or high interference (constants in the module docstring)."""

    level: str = "low"
    cutoff_wavenumber_rad_per_m: float = 0.8246
    roll_off_wavenumber_rad_per_m: float = 0.0206
    cross_level_wavenumber_rad_per_m: float = 0.4380
    half_gauge_m: float = 0.75

    def __post_init__(self) -> None:
        if self.level not in GERMAN_LEVELS:
            raise InputError(f"German spectrum level must be one of {', '.join(GERMAN_LEVELS)}, got '{self.level}'")

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"german_{self.level}"

    @property
    def alignment_coefficient_m_rad(self) -> float:
        return {"low": 2.119e-7, "high": 6.125e-7}[self.level]

    @property
    def vertical_coefficient_m_rad(self) -> float:
        return {"low": 4.032e-7, "high": 10.80e-7}[self.level]

    def _shape(self, wavenumber: np.ndarray) -> np.ndarray:
        omega_squared = np.asarray(wavenumber, dtype=float) ** 2
        cutoff_squared = self.cutoff_wavenumber_rad_per_m**2
        return cutoff_squared / (
            (omega_squared + self.roll_off_wavenumber_rad_per_m**2) * (omega_squared + cutoff_squared)
        )

    def alignment_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        return self.alignment_coefficient_m_rad * self._shape(wavenumber_rad_per_m)

    def vertical_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        return self.vertical_coefficient_m_rad * self._shape(wavenumber_rad_per_m)

    def cross_level_angle_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        """The published cross-level spectrum, of the angle dz/(2b), rad^2/(rad/m)."""
        omega_squared = np.asarray(wavenumber_rad_per_m, dtype=float) ** 2
        return (
            self.vertical_coefficient_m_rad
            / self.half_gauge_m**2
            * self._shape(wavenumber_rad_per_m)
            * omega_squared
            / (omega_squared + self.cross_level_wavenumber_rad_per_m**2)
        )

    def cross_level_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        return (2.0 * self.half_gauge_m) ** 2 * self.cross_level_angle_psd(wavenumber_rad_per_m)


# FRA class: (A_v, A_a in cm^2*rad/m, Omega_s in rad/m)
_FRA_CONSTANTS = {
    1: (1.2107, 3.3634, 0.6046),
    2: (1.0181, 1.2107, 0.9308),
    3: (0.6816, 0.4128, 0.8520),
    4: (0.5376, 0.3027, 1.1312),
    5: (0.2095, 0.0762, 0.8209),
    6: (0.0339, 0.0339, 0.4380),
}


@dataclass(frozen=True)
class FraSpectrum(IrregularitySpectrum):
    """US FRA track class 1 (worst) to 6 (best), constants in the module docstring."""

    track_class: int = 6
    cutoff_wavenumber_rad_per_m: float = 0.8245
    scale_factor: float = 0.25

    def __post_init__(self) -> None:
        if self.track_class not in FRA_CLASSES:
            raise InputError(f"FRA track class must be 1-6, got {self.track_class!r}")

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"fra_{self.track_class}"

    def _constants_m(self) -> tuple[float, float, float]:
        vertical_cm2, alignment_cm2, cross_level_wavenumber = _FRA_CONSTANTS[self.track_class]
        return vertical_cm2 * 1e-4, alignment_cm2 * 1e-4, cross_level_wavenumber

    def _profile_shape(self, wavenumber: np.ndarray) -> np.ndarray:
        omega_squared = np.asarray(wavenumber, dtype=float) ** 2
        cutoff_squared = self.cutoff_wavenumber_rad_per_m**2
        with np.errstate(divide="ignore"):
            return self.scale_factor * cutoff_squared / (omega_squared * (omega_squared + cutoff_squared))

    def alignment_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        return self._constants_m()[1] * self._profile_shape(wavenumber_rad_per_m)

    def vertical_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        return self._constants_m()[0] * self._profile_shape(wavenumber_rad_per_m)

    def cross_level_psd(self, wavenumber_rad_per_m: np.ndarray) -> np.ndarray:
        vertical, _, cross_level_wavenumber = self._constants_m()
        omega_squared = np.asarray(wavenumber_rad_per_m, dtype=float) ** 2
        cutoff_squared = self.cutoff_wavenumber_rad_per_m**2
        return (
            4.0
            * self.scale_factor
            * vertical
            * cutoff_squared
            / ((omega_squared + cutoff_squared) * (omega_squared + cross_level_wavenumber**2))
        )


def spectrum(name: str) -> IrregularitySpectrum:
    """A spectrum by name: ``german_low``, ``german_high``, ``fra_1`` ... ``fra_6``."""
    if name.startswith("german_"):
        return GermanSpectrum(level=name.removeprefix("german_"))
    if name.startswith("fra_") and name.removeprefix("fra_").isdigit():
        return FraSpectrum(track_class=int(name.removeprefix("fra_")))
    if name.lower().startswith(("tbt", "tb/t", "chinese", "china")):
        raise InputError(
            f"track spectrum '{name}': the Chinese TB/T 3352 constants are not included (not verified against "
            "the standard); use a measured irregularity CSV or german_low/german_high/fra_1..fra_6"
        )
    raise InputError(f"unknown track spectrum '{name}' (german_low, german_high, fra_1 ... fra_6)")


def band_variance_m2(psd, minimum_wavelength_m: float, maximum_wavelength_m: float) -> float:
    """Integral of a PSD (callable of Omega, m^2/(rad/m)) over the wavelength band, m^2."""
    from scipy.integrate import quad

    lower, upper = 2 * math.pi / maximum_wavelength_m, 2 * math.pi / minimum_wavelength_m
    value, _ = quad(lambda omega: float(psd(np.array(omega))), lower, upper, limit=500)
    return float(value)


# --------------------------------------------------------------------------------------------------------------
# Irregularities along the track


class TrackIrregularity(ABC):
    """Alignment and cross-level as functions of the distance along the track."""

    @abstractmethod
    def alignment_m(self, distance_m: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def cross_level_m(self, distance_m: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def alignment_slope(self, distance_m: np.ndarray) -> np.ndarray:
        """d(alignment)/ds, m/m."""

    @abstractmethod
    def cross_level_slope(self, distance_m: np.ndarray) -> np.ndarray:
        """d(cross-level)/ds, m/m."""


@dataclass(frozen=True)
class SinusoidalIrregularity(TrackIrregularity):
    """The paper's periodic excitation (section 5.3.2): a sinusoid of 10 m wavelength and 4 mm amplitude.

    Attributes
    ----------
    wavelength_m : 10 m in the paper
    alignment_amplitude_m : 4 mm in the paper
    cross_level_amplitude_m : 0 by default (the paper's vertical input does not enter the lateral model)
    """

    wavelength_m: float = 10.0
    alignment_amplitude_m: float = 0.004
    cross_level_amplitude_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wavelength_m) and self.wavelength_m > 0):
            raise InputError(f"sinusoid wavelength must be positive, got {self.wavelength_m} m")

    @property
    def wavenumber_rad_per_m(self) -> float:
        return 2 * math.pi / self.wavelength_m

    def alignment_m(self, distance_m):
        return self.alignment_amplitude_m * np.sin(self.wavenumber_rad_per_m * np.asarray(distance_m, dtype=float))

    def cross_level_m(self, distance_m):
        return self.cross_level_amplitude_m * np.sin(self.wavenumber_rad_per_m * np.asarray(distance_m, dtype=float))

    def alignment_slope(self, distance_m):
        k = self.wavenumber_rad_per_m
        return self.alignment_amplitude_m * k * np.cos(k * np.asarray(distance_m, dtype=float))

    def cross_level_slope(self, distance_m):
        k = self.wavenumber_rad_per_m
        return self.cross_level_amplitude_m * k * np.cos(k * np.asarray(distance_m, dtype=float))


class SampledIrregularity(TrackIrregularity):
    """An irregularity given on a distance grid (synthesised or measured), cubic-spline interpolated.

    Evaluating outside the grid raises InputError: a simulation must not silently run off the track.
    """

    def __init__(self, distance_m: np.ndarray, alignment_m: np.ndarray, cross_level_m: np.ndarray, source: str):
        from scipy.interpolate import CubicSpline

        self.distance_m = np.asarray(distance_m, dtype=float)
        self.alignment = np.asarray(alignment_m, dtype=float)
        self.cross_level = np.asarray(cross_level_m, dtype=float)
        self.source = source
        if self.distance_m.ndim != 1 or self.distance_m.size < 4:
            raise InputError(f"{source}: an irregularity needs at least 4 points")
        if not (self.alignment.shape == self.cross_level.shape == self.distance_m.shape):
            raise InputError(f"{source}: distance, alignment and cross-level must have the same length")
        if np.any(np.diff(self.distance_m) <= 0):
            raise InputError(f"{source}: distance must be strictly increasing")
        self._alignment_spline = CubicSpline(self.distance_m, self.alignment)
        self._cross_level_spline = CubicSpline(self.distance_m, self.cross_level)

    @property
    def start_m(self) -> float:
        return float(self.distance_m[0])

    @property
    def end_m(self) -> float:
        return float(self.distance_m[-1])

    def _checked(self, distance_m) -> np.ndarray:
        distance = np.asarray(distance_m, dtype=float)
        if distance.size and (distance.min() < self.start_m - 1e-9 or distance.max() > self.end_m + 1e-9):
            raise InputError(
                f"{self.source}: track defined on {self.start_m:.2f}..{self.end_m:.2f} m, asked for "
                f"{distance.min():.2f}..{distance.max():.2f} m"
            )
        return distance

    def alignment_m(self, distance_m):
        return self._alignment_spline(self._checked(distance_m))

    def cross_level_m(self, distance_m):
        return self._cross_level_spline(self._checked(distance_m))

    def alignment_slope(self, distance_m):
        return self._alignment_spline(self._checked(distance_m), 1)

    def cross_level_slope(self, distance_m):
        return self._cross_level_spline(self._checked(distance_m), 1)


def synthesise_profile(
    psd,
    rng: np.random.Generator,
    length_m: float,
    spacing_m: float = 0.05,
    minimum_wavelength_m: float = 1.0,
    maximum_wavelength_m: float = 120.0,
) -> np.ndarray:
    """One realisation of a stationary profile with one-sided PSD ``psd`` (callable of Omega), m.

    Harmonic superposition on the FFT grid Omega_k = 2 pi k / (N dx): amplitude sqrt(2 S(Omega_k) dOmega) for
    Omega_k inside the wavelength band (0 outside), phase uniform in [0, 2 pi) from ``rng``. Returns N =
    round(length/spacing) samples at spacing ``spacing_m``; its mean square is exactly sum_k S(Omega_k) dOmega.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("synthesise_profile needs an explicit numpy.random.Generator")
    if not (0 < spacing_m and 0 < minimum_wavelength_m < maximum_wavelength_m and length_m > 0):
        raise InputError("track synthesis needs spacing > 0 and 0 < minimum wavelength < maximum wavelength")
    if minimum_wavelength_m < 2 * spacing_m:
        raise InputError(
            f"minimum wavelength {minimum_wavelength_m} m is below the Nyquist limit of the {spacing_m} m spacing"
        )
    count = int(round(length_m / spacing_m))
    count += count % 2  # even, so the FFT grid has a Nyquist line
    wavenumber_step = 2 * math.pi / (count * spacing_m)
    wavenumbers = wavenumber_step * np.arange(count // 2 + 1)
    in_band = (wavenumbers >= 2 * math.pi / maximum_wavelength_m) & (wavenumbers <= 2 * math.pi / minimum_wavelength_m)
    in_band[0] = in_band[-1] = False  # no mean, no Nyquist line (its phase cannot be random)
    amplitudes = np.zeros_like(wavenumbers)
    amplitudes[in_band] = np.sqrt(2.0 * np.asarray(psd(wavenumbers[in_band])) * wavenumber_step)
    phases = rng.uniform(0.0, 2 * math.pi, size=wavenumbers.size)
    # irfft(X)[n] = (2/N) sum_k Re(X_k e^{i 2 pi k n / N}) for 0 < k < N/2: X_k = N/2 A_k e^{i theta_k}
    spectrum_values = 0.5 * count * amplitudes * np.exp(1j * phases)
    return np.fft.irfft(spectrum_values, n=count)


def synthesise_irregularity(
    track_spectrum: IrregularitySpectrum,
    rng: np.random.Generator,
    length_m: float,
    start_m: float = -50.0,
    spacing_m: float = 0.05,
    minimum_wavelength_m: float = 1.0,
    maximum_wavelength_m: float = 120.0,
) -> SampledIrregularity:
    """A random irregularity (alignment and cross-level, independent) from a spectrum.

    The track starts at ``start_m`` (negative, so that the trailing wheelsets have track under them at s = 0)
    and is ``length_m`` long. Alignment and cross-level are drawn from ``rng`` in that order.
    """
    alignment = synthesise_profile(
        track_spectrum.alignment_psd, rng, length_m, spacing_m, minimum_wavelength_m, maximum_wavelength_m
    )
    cross_level = synthesise_profile(
        track_spectrum.cross_level_psd, rng, length_m, spacing_m, minimum_wavelength_m, maximum_wavelength_m
    )
    distance = start_m + spacing_m * np.arange(alignment.size)
    return SampledIrregularity(distance, alignment, cross_level, source=f"synthesised {track_spectrum.name}")


def read_irregularity_csv(path: str | Path) -> SampledIrregularity:
    """Read a measured irregularity (format in the module docstring); InputError names file, row and column."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as stream:
            rows = list(csv.reader(stream))
    except FileNotFoundError:
        raise InputError(f"{path}: irregularity file not found") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError(f"{path}: empty file (expected a header distance_m,alignment_m,cross_level_m)")
    header = [cell.strip() for cell in rows[0]]
    columns: dict[str, tuple[int, float]] = {}
    for quantity in ("distance", "alignment", "cross_level"):
        units = ("m",) if quantity == "distance" else ("m", "mm")
        found = [(header.index(f"{quantity}_{unit}"), unit) for unit in units if f"{quantity}_{unit}" in header]
        if not found:
            wanted = " or ".join(f"{quantity}_{unit}" for unit in units)
            raise InputError(f"{path}: row 1: column {wanted} missing (header: {', '.join(header)})")
        if len(found) > 1:
            raise InputError(f"{path}: row 1: column {quantity} given twice ({quantity}_m and {quantity}_mm)")
        column, unit = found[0]
        columns[quantity] = (column, 1e-3 if unit == "mm" else 1.0)
    data = {quantity: [] for quantity in columns}
    for row_number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        for quantity, (column, scale) in columns.items():
            name = header[column]
            if column >= len(row):
                raise InputError(f"{path}: row {row_number}, column {name}: value missing")
            value = parse_number(row[column], path, row_number, name)
            value *= scale
            if quantity != "distance" and abs(value) > _PLAUSIBLE_IRREGULARITY_M:
                raise InputError(
                    f"{path}: row {row_number}, column {name}: {value:g} m is implausible for a track irregularity "
                    "(mm given as m?)"
                )
            if quantity == "distance" and data["distance"] and value <= data["distance"][-1]:
                raise InputError(f"{path}: row {row_number}, column {name}: distance not strictly increasing")
            data[quantity].append(value)
    if len(data["distance"]) < 4:
        raise InputError(f"{path}: needs at least 4 data rows, found {len(data['distance'])}")
    return SampledIrregularity(
        np.array(data["distance"]), np.array(data["alignment"]), np.array(data["cross_level"]), source=str(path)
    )


# --------------------------------------------------------------------------------------------------------------
# Speed profiles and the inputs under each wheelset


class SpeedProfile(ABC):
    """Distance travelled by the leading wheelset and its speed as functions of time."""

    @abstractmethod
    def distance_m(self, time_s: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def speed_m_per_s(self, time_s: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ConstantSpeed(SpeedProfile):
    """s(t) = s0 + v t."""

    speed: float
    start_distance_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise InputError(f"speed must be positive, got {self.speed} m/s")

    def distance_m(self, time_s):
        return self.start_distance_m + self.speed * np.asarray(time_s, dtype=float)

    def speed_m_per_s(self, time_s):
        return np.full(np.shape(time_s), self.speed, dtype=float)


@dataclass(frozen=True)
class SpeedRamp(SpeedProfile):
    """Speed rising linearly from ``start_speed`` to ``end_speed`` over ``duration_s``, constant after.

    The paper's ramp (section 5.3.2) is 0 -> 140 km/h over 1000 s: ``SpeedRamp()``.
    """

    start_speed: float = 0.0
    end_speed: float = 140.0 / 3.6
    duration_s: float = 1000.0
    start_distance_m: float = 0.0

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and self.start_speed >= 0 and self.end_speed >= 0):
            raise InputError("speed ramp needs duration > 0 and speeds >= 0")

    @property
    def acceleration_m_per_s2(self) -> float:
        return (self.end_speed - self.start_speed) / self.duration_s

    def speed_m_per_s(self, time_s):
        t = np.clip(np.asarray(time_s, dtype=float), 0.0, None)
        return np.where(t < self.duration_s, self.start_speed + self.acceleration_m_per_s2 * t, self.end_speed)

    def distance_m(self, time_s):
        t = np.clip(np.asarray(time_s, dtype=float), 0.0, None)
        ramp_time = np.minimum(t, self.duration_s)
        ramp_distance = self.start_speed * ramp_time + 0.5 * self.acceleration_m_per_s2 * ramp_time**2
        return self.start_distance_m + ramp_distance + self.end_speed * (t - ramp_time)


@dataclass(frozen=True)
class TrackInputSeries:
    """Track inputs w(t) and their rates w'(t) on a time grid, columns in ``names`` order.

    Attributes
    ----------
    time_s : (T,)
    values : (T, m), m for the alignment and cross-level inputs
    rates : (T, m), m/s
    names : the vehicle's track_input_names
    """

    time_s: np.ndarray
    values: np.ndarray
    rates: np.ndarray
    names: tuple[str, ...]


def _input_kind(name: str) -> str:
    if name.startswith(("alignment", "track_lateral")):
        return "alignment"
    if name.startswith("cross_level"):
        return "cross_level"
    raise InputError(f"track input '{name}' is neither an alignment nor a cross-level input")


def track_input_series(
    names: tuple[str, ...],
    distances_behind_leader_m: tuple[float, ...],
    irregularity: TrackIrregularity,
    speed_profile: SpeedProfile,
    time_s: np.ndarray,
) -> TrackInputSeries:
    """The input under each wheelset: the irregularity at s(t) - d_j, and its rate slope * v(t).

    Parameters
    ----------
    names : track input names, each starting with "alignment"/"track_lateral" or "cross_level"
    distances_behind_leader_m : d_j of each input's wheelset behind the leading wheelset, m
    irregularity : the track
    speed_profile : s(t) and v(t) of the leading wheelset
    time_s : the time grid, s
    """
    if len(names) != len(distances_behind_leader_m):
        raise InputError("one distance behind the leading wheelset per track input is needed")
    time_s = np.asarray(time_s, dtype=float)
    distance = speed_profile.distance_m(time_s)
    speed = speed_profile.speed_m_per_s(time_s)
    values = np.empty((time_s.size, len(names)))
    rates = np.empty_like(values)
    for column, (name, behind) in enumerate(zip(names, distances_behind_leader_m, strict=True)):
        position = distance - behind
        if _input_kind(name) == "alignment":
            values[:, column] = irregularity.alignment_m(position)
            rates[:, column] = irregularity.alignment_slope(position) * speed
        else:
            values[:, column] = irregularity.cross_level_m(position)
            rates[:, column] = irregularity.cross_level_slope(position) * speed
    return TrackInputSeries(time_s=time_s, values=values, rates=rates, names=tuple(names))


def vehicle_track_inputs(
    vehicle,
    irregularity: TrackIrregularity,
    time_s: np.ndarray,
    speed_profile: SpeedProfile | None = None,
) -> TrackInputSeries:
    """Track inputs for a :class:`~efclab.models.vehicle.base.LinearVehicle` on a time grid.

    The wheelset distances follow from the vehicle's ``track_input_delays_s`` times the speed it was built for
    (d_j = tau_j v); the speed profile defaults to that constant speed.
    """
    speed_profile = speed_profile if speed_profile is not None else ConstantSpeed(vehicle.speed_m_per_s)
    distances = tuple(delay * vehicle.speed_m_per_s for delay in vehicle.track_input_delays_s)
    return track_input_series(tuple(vehicle.track_input_names), distances, irregularity, speed_profile, time_s)


@dataclass(frozen=True)
class FadedIrregularity(TrackIrregularity):
    """An irregularity that is zero up to ``start_m`` and fades in (raised cosine) over ``length_m``."""

    base: TrackIrregularity
    start_m: float
    length_m: float

    def _taper(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        distance = np.asarray(distance_m, dtype=float)
        if self.length_m <= 0:
            taper = (distance >= self.start_m).astype(float)
            return taper, np.zeros_like(distance)
        fraction = np.clip((distance - self.start_m) / self.length_m, 0.0, 1.0)
        taper = 0.5 - 0.5 * np.cos(np.pi * fraction)
        inside = (fraction > 0.0) & (fraction < 1.0)
        slope = np.where(inside, 0.5 * np.pi / self.length_m * np.sin(np.pi * fraction), 0.0)
        return taper, slope

    def _clipped(self, distance_m: np.ndarray) -> np.ndarray:
        # Before start_m the base is not needed (and a sampled track may not exist there).
        return np.maximum(np.asarray(distance_m, dtype=float), self.start_m)

    def alignment_m(self, distance_m):
        taper, _ = self._taper(distance_m)
        return taper * self.base.alignment_m(self._clipped(distance_m))

    def cross_level_m(self, distance_m):
        taper, _ = self._taper(distance_m)
        return taper * self.base.cross_level_m(self._clipped(distance_m))

    def alignment_slope(self, distance_m):
        taper, slope = self._taper(distance_m)
        clipped = self._clipped(distance_m)
        return slope * self.base.alignment_m(clipped) + taper * self.base.alignment_slope(clipped)

    def cross_level_slope(self, distance_m):
        taper, slope = self._taper(distance_m)
        clipped = self._clipped(distance_m)
        return slope * self.base.cross_level_m(clipped) + taper * self.base.cross_level_slope(clipped)


@dataclass(frozen=True)
class HeldRamp(SpeedProfile):
    """A constant ``start_speed`` for ``hold_s``, then a linear ramp to ``end_speed`` over ``ramp_s``, then constant.

    Attributes
    ----------
    start_speed, end_speed : m/s (> 0)
    hold_s, ramp_s : s
    """

    start_speed: float
    end_speed: float
    hold_s: float
    ramp_s: float

    def __post_init__(self) -> None:
        if not (self.start_speed > 0 and self.end_speed > 0 and self.hold_s >= 0 and self.ramp_s > 0):
            raise InputError("a held speed ramp needs positive speeds, hold >= 0 and ramp > 0")

    @property
    def acceleration_m_per_s2(self) -> float:
        return (self.end_speed - self.start_speed) / self.ramp_s

    def speed_m_per_s(self, time_s):
        ramp_time = np.clip(np.asarray(time_s, dtype=float) - self.hold_s, 0.0, self.ramp_s)
        return self.start_speed + self.acceleration_m_per_s2 * ramp_time

    def distance_m(self, time_s):
        time = np.asarray(time_s, dtype=float)
        ramp_time = np.clip(time - self.hold_s, 0.0, self.ramp_s)
        after = np.clip(time - self.hold_s - self.ramp_s, 0.0, None)
        return (
            self.start_speed * np.minimum(time, self.hold_s)
            + self.start_speed * ramp_time
            + 0.5 * self.acceleration_m_per_s2 * ramp_time**2
            + self.end_speed * after
        )
