//! The digital-twin index: entities, parts, joints and regions of a scene file, and per-layout state (sampled initial states x0).
