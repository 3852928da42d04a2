//! The paper's experiments and planning-quality metrics.
pub mod modes;
