"""Parameters of a Parrot Bebop 2 carrying an NVIDIA Jetson TX2 (GapFlyt Sec. IV-A).

The paper gives the flying weight (680 g) and the outer dimensions
(32.8 × 38.2 × 12 cm). The rest is estimated for a quadrotor of that size
and documented here: rotors of 7.5 cm radius at the corners of the
footprint, inertia of a 0.68 kg box-like body with its arms, a thrust-to-weight
ratio of about 2.4 at 1100 rad/s, and the low-level gains of rotorpy's
``cmd_vel`` / ``cmd_ctatt`` loops scaled to that inertia. The dictionary has
the keys of rotorpy's ``quad_params`` (see ``rotorpy/vehicles/hummingbird_params.py``).
"""

from __future__ import annotations

import numpy as np

from gapflyt.vehicle.body import ClearanceEllipsoid

__all__ = ["BEBOP2_TX2_PARAMS", "BEBOP2_TX2_BODY", "BEBOP2_TX2_MASS_KG", "BEBOP2_TX2_DIMENSIONS_M",
           "BEBOP2_TX2_AXIS_RATIO"]

#: Flying weight with the TX2, kg (paper Sec. IV-A).
BEBOP2_TX2_MASS_KG = 0.680
#: Length (body x), width (body y), height (body z), metres (paper: 32.8 × 38.2 × 12 cm).
BEBOP2_TX2_DIMENSIONS_M = (0.328, 0.382, 0.120)
#: Clearance ellipsoid with the half dimensions as semi-axes.
BEBOP2_TX2_BODY = ClearanceEllipsoid.from_dimensions(*BEBOP2_TX2_DIMENSIONS_M)
#: Height over width: the minor/major axis ratio of the vehicle seen from behind
#: (12 cm / 38.2 cm), the shape of the safe ellipse in an opening (Sec. III-A).
BEBOP2_TX2_AXIS_RATIO = BEBOP2_TX2_DIMENSIONS_M[2] / BEBOP2_TX2_DIMENSIONS_M[1]

_ROTOR_RADIUS_M = 0.075
# Hubs one rotor radius inside the footprint, so the props reach its edges.
_HUB_X = 0.5 * BEBOP2_TX2_DIMENSIONS_M[0] - _ROTOR_RADIUS_M
_HUB_Y = 0.5 * BEBOP2_TX2_DIMENSIONS_M[1] - _ROTOR_RADIUS_M

#: rotorpy ``quad_params`` of the Bebop 2 + TX2.
BEBOP2_TX2_PARAMS = {
    "mass": BEBOP2_TX2_MASS_KG,
    "Ixx": 2.6e-3,  # kg m^2: the wider body axis
    "Iyy": 2.3e-3,
    "Izz": 4.5e-3,
    "Ixy": 0.0,
    "Iyz": 0.0,
    "Ixz": 0.0,
    "num_rotors": 4,
    "rotor_radius": _ROTOR_RADIUS_M,
    "rotor_pos": {
        "r1": np.array([_HUB_X, _HUB_Y, 0.0]),
        "r2": np.array([_HUB_X, -_HUB_Y, 0.0]),
        "r3": np.array([-_HUB_X, -_HUB_Y, 0.0]),
        "r4": np.array([-_HUB_X, _HUB_Y, 0.0]),
    },
    "rotor_directions": np.array([1, -1, 1, -1]),
    "rI": np.array([0.0, 0.0, 0.0]),
    # Parasitic drag, N/(m/s)^2, and rotor aerodynamics scaled from rotorpy's
    # Hummingbird (a quadrotor of similar size).
    "c_Dx": 0.6e-2,
    "c_Dy": 0.6e-2,
    "c_Dz": 1.2e-2,
    "k_eta": 3.45e-6,  # N/(rad/s)^2: 4.2 N per rotor at 1100 rad/s
    "k_m": 6.9e-8,  # N m/(rad/s)^2: 2 % of the thrust coefficient
    "k_d": 1.0e-4,
    "k_z": 2.0e-4,
    "k_h": 2.5e-3,
    "k_flap": 0.0,
    "tau_m": 0.01,  # s: motor response time
    "rotor_speed_min": 0.0,
    "rotor_speed_max": 1100.0,
    "motor_noise_std": 0.0,
    # Low-level loops of the cmd_vel / cmd_ctatt abstractions.
    "k_w": 1.0,
    "k_v": 10.0,  # 1/s: world velocity P gain of cmd_vel (time constant 0.1 s, rotorpy default)
    "kp_att": 1600.0,  # 1/s^2: attitude stiffness (40 rad/s: four times the velocity loop, so it settles in 0.4 s)
    "kd_att": 80.0,  # 1/s: critically damped
}
