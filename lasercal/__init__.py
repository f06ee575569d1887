"""lasercal: one camera and one line laser as a calibrated 3-D obstacle sensor for mobile robots."""

__version__ = "0.1.0"
