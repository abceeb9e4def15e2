"""Identification of an arm from measurements: excitation design, records, frequency-domain start, grey-box fit."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "Excitation": ".excitation",
    "design_excitation": ".excitation",
    "excitation_band": ".excitation",
    "JointRecord": ".data",
    "read_record": ".data",
    "held": ".data",
    "Identification": ".fit",
    "identify": ".fit",
    "FrequencyStart": ".frf",
    "frf_start": ".frf",
    "frf_estimate": ".frf",
})
