"""USV wave motion: sea-state synthesis, rosbag2/mcap bag writing, CSV import, and a player node that replays base motion."""
