//! The paper's experiments and planning-quality metrics.
