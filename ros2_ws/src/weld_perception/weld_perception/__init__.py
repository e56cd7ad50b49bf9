"""Seam detection in camera images, camera calibration to the robot frame, camera and bag sources."""
