"""detection stage of hybridauv: onboard fault detection (actuator feedback, measurement plausibility, declarations)."""
