//! Execution operators (grasp-and-transport, place-release, grasped-articulation, surface-push), symbolic screening and admissible subtask orders.
