"""Frames with recorded odometry and IMU attitude, as a flight would give them."""

from gapflyt.geometry.camera import rotation_about_axis
from gapflyt.sources import Frame, PoseEstimate


def recorded_frames(images, dt_s=0.1, odometry_lag_s=0.01):
    """Frames at t = i * dt_s with odometry `odometry_lag_s` later and IMU attitude at the same time."""
    frames = []
    for i, img in enumerate(images):
        t = i * dt_s
        rot = rotation_about_axis((0, 0, 1), 5.0 * i)  # yawing 5 degrees per frame
        frames.append(Frame(
            index=i, time_s=t, image=img,
            odometry=PoseEstimate(time_s=t + odometry_lag_s, offset_s=odometry_lag_s, rotation=rot,
                                  position=[0.1 * i, 2.0, 1.0], velocity=[1.0, 0.5, 0.0],
                                  body_rates=[0.0, 0.0, 0.9]),
            attitude=PoseEstimate(time_s=t, offset_s=0.0, rotation=rot, body_rates=[0.0, 0.0, 0.9]),
        ))
    return frames
