//! The manipulation knowledge K = (O, S, C, R, A): CRAM-style designators, subtasks, conditions, references, variations; the file format and the structural checks.
