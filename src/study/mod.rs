//! The paper's experiments and planning-quality metrics.
//!
//! - [`grasp`]: the grasp-guidance ablation (Table 2), its tables, CSVs and chart.
//! - [`metrics`]: planning-quality metrics of one complete plan, shared by the studies.

pub mod grasp;
pub mod metrics;
