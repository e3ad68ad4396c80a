"""The flight log's layout, declared once: the recorder (sim/recorder.py) and the batch
(sim/batch.py) write these columns, and the schema bounds a scenario's log size from them
before anything is flown (config cannot import sim: imports point one way)."""

from __future__ import annotations

# Logged per sample: name → width (1 = scalar column).
LOG_COLUMNS: dict[str, int] = {
    "t_s": 1,
    "pos_m": 3,
    "vel_m_s": 3,
    "quat_wxyz": 4,
    "euler_rad": 3,
    "nu_rad_s": 3,
    "pos_d_m": 3,
    "vel_d_m_s": 3,
    "acc_d_m_s2": 3,
    "eta_d_rad": 3,
    "eta_d_filtered_rad": 3,
    "nu_d_rad_s": 3,
    "nu_d_dot_rad_s2": 3,
    "e_rad_s": 3,
    "u_n": 1,
    "tau_cmd_nm": 3,
    "wrench_achieved": 4,
    "thrust_cmd_n": 4,
    "rotor_thrust_n": 4,
    "w1_hat": 3,
    "w2_hat_kg_m2": 3,
    "saturated": 1,
    "adapting": 1,
}

# What a batch keeps per flight when it does not keep full logs (sim/batch.py): what summaries need.
SUMMARY_COLUMNS: dict[str, int] = {"t_s": 1, "nu_rad_s": 3, "rotor_thrust_n": 4, "w2_hat_kg_m2": 3}
