//! Time parameterisation (placeholder).
