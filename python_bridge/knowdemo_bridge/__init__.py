"""knowdemo_bridge: the Python side of knowdemo's embedded-interpreter bridge.

Rust (crate ``knowdemo-ffi``) calls into these modules for the Franka Panda's kinematics and collision
checking (Pinocchio + coal), Drake plants, planning, contact simulation and rendering, and toppra time
parameterisation. Infeasible is a result (a status field), never an exception: exceptions are faults.
"""

__version__ = "0.1.0"
