//! Grounding of knowledge references against the scene index and selection of execution alternatives xi = (p, m, h).
