"""Factory calibration (seed paper, section 5): the plan, the fit, the calibration file."""
