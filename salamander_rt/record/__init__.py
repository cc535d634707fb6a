"""One MCAP file per run: ROS 2 message schemas, CDR, written off the control thread."""
