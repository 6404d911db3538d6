"""A plant of your own for smofdi: the pitch dynamics of an aircraft with an elevator and a
canard, nonlinear in the angle of attack. Run it with

    smofdi simulate --plant docs/plants/pitch_plant.py:PitchPlant --fault stuck:elevator:0.02:5:inf

smofdi needs ``state_names``, ``input_names``, ``dynamics(t, x, u)`` and ``trim()``;
``limits`` (each surface's deflection limit, rad), ``C`` (what is measured) and ``D`` (where
an uncertainty enters, for the observers' design) are optional. This plant has no ``D``: a
gust on alpha together with either surface would explain any motion in the alpha-q plane,
and the two surfaces' faults could no longer be told apart.

Model (short period plus pitch attitude, level flight at speed V):

    alpha' = q - (L_a sin(alpha) cos(alpha) + L_e d_e + L_c d_c) + g cos(theta - alpha) / V
    q'     = M_a sin(alpha) + M_q q + M_e d_e + M_c d_c
    theta' = q
"""

import math

import numpy as np


class PitchPlant:
    state_names = ("alpha", "q", "theta")
    input_names = ("elevator", "canard")
    limits = (math.radians(25.0), math.radians(25.0))

    V = 200.0  # m/s
    g = 9.81
    L_a, L_e, L_c = 1.2, 0.15, 0.3  # 1/s, 1/s per rad
    M_a, M_q, M_e, M_c = -4.0, -1.5, -12.0, 6.0  # 1/s^2, 1/s, 1/s^2 per rad

    def dynamics(self, t, x, u):
        alpha, q, theta = x
        de, dc = u
        lift = self.L_a * math.sin(alpha) * math.cos(alpha) + self.L_e * de + self.L_c * dc
        return np.array([
            q - lift + self.g * math.cos(theta - alpha) / self.V,
            self.M_a * math.sin(alpha) + self.M_q * q + self.M_e * de + self.M_c * dc,
            q,
        ])

    def trim(self):
        """Level flight (theta = alpha, q = 0) at alpha = 3 deg: the two surfaces that make
        alpha' = 0 and q' = 0 there (two linear equations in the deflections)."""
        alpha = math.radians(3.0)
        lift = self.g / self.V - self.L_a * math.sin(alpha) * math.cos(alpha)
        surfaces = np.linalg.solve([[self.L_e, self.L_c], [self.M_e, self.M_c]],
                                   [lift, -self.M_a * math.sin(alpha)])
        return np.array([alpha, 0.0, alpha]), surfaces
