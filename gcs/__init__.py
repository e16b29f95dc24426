"""Ground control: the planner and the mission manager, the ground-station process and its
MAVLink client, the recorder, replay and analysis, ``coopnav run``, and the command line."""
