//! Motion evidence: per-object pose tracks in the source camera frame, relative motion, scaling to target dimensions, resampling.
