"""Defaults shared by every module: one place for each number."""

#: Standard gravity (m/s^2), the default `Model.g` and the default of every `g=` argument.
G = 9.81

#: The paper's initial tilt $(u_1, u_2)$ of `upright_state` (about 0.02 rad in roll and pitch).
PAPER_TILT = (0.02, 0.02)
