"""rosbag2 (MCAP) bags written with rosbags, deterministically, and the highD -> bag converter."""
