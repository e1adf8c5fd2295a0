//! formica-host library (skeleton).
