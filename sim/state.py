"""Layout of the packed arrays the compiled kernels share (state, parameters, control memory).

The vehicle state is a float64 vector of 16 entries in the NED ground frame (the paper's 12
states plus the four rotor speeds):

====  =======================  ==========================================
idx   name                     unit
====  =======================  ==========================================
0-2   north, east, down        m (NED position of the centre of mass)
3-5   v_north, v_east, v_down  m/s (ground-frame velocity)
6-8   phi, theta, psi          rad (roll, pitch, yaw; ZYX Euler angles)
9-11  p, q, r                  rad/s (body angular rates)
12-15 w1..w4                   rad/s (rotor speeds: 1 front, 2 right, 3 back, 4 left)
====  =======================  ==========================================
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

N_STATE = 16
POS = slice(0, 3)
VEL = slice(3, 6)
EULER = slice(6, 9)
RATES = slice(9, 12)
ROTORS = slice(12, 16)

# Dynamics parameter vector (see sim.params.dynamics_params).
P_MASS = 0
P_JXX = 1
P_JYY = 2
P_JZZ = 3
P_JR = 4
P_KT = 5
P_KQ = 6
P_ARM = 7
P_KDX = 8
P_KDY = 9
P_KDZ = 10
P_G = 11
P_WMIN = 12
P_WMAX = 13
N_PARAMS = 14

GRAVITY_M_S2 = 9.80665


def initial_state(pos_ned: npt.ArrayLike, yaw_rad: float = 0.0) -> FloatArray:
    """A vehicle at rest at `pos_ned` (3,) with heading `yaw_rad`, rotors stopped; shape (16,)."""
    state = np.zeros(N_STATE)
    state[POS] = np.asarray(pos_ned, dtype=np.float64)
    state[8] = yaw_rad
    return state
