"""Ground control: the MAVLink client of the mission manager, the command line, and (as they
land) the planner, recorder, replay and analysis."""
