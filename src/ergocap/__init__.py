"""ergocap: wearable-IMU ergonomics, from raw sensor data to joint angles, loads and risk.

Stages (one sub-package each): ``io`` (recordings in and out), ``rotations`` (quaternion
math), ``body`` (segment model and anthropometry), ``calibration`` (sensor-to-segment),
``kinematics`` (segment orientations, joint angles, positions), ``validation`` (optical
ground truth), ``cli`` (the ``ergocap`` command).
"""

__version__ = "0.1.0"
