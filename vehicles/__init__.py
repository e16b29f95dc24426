"""The robotic sensors of paper Section III-A: kinematics, vehicle geometry A_i, sensor field of
view S_i, low-level controllers, and the records shared by every process (scenarios, frames,
MAVLink conventions). Pure: no sockets, clocks or files except the scenario loader."""
