//! Demonstration records: MCAP episodes and dataset exports.
