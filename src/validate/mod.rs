//! Simulation requests, subtask predicate monitors and execution-label verification.
