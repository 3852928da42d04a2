//! Geometric sampling: antipodal grasps on object meshes, approach cones, placements.
