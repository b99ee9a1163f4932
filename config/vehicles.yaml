# Two-axle vehicles for the 13-DOF road-bridge-vehicle model (issue 4).
# Parameters: the paper's Table A1 ("Evaluation of Ride Comfort under Vortex-Induced Vibration
# of Long-Span Bridge"). Add your own vehicle types below with the same keys; every key is
# required and checked on load (positive masses, stiffnesses, lengths; non-negative damping).
#
# Units are in the key names: kg, kg*m^2, kN/m, kN*s/m, m.
#   m_s_kg            sprung (body) mass
#   m_t_front_kg      each front wheel (unsprung) mass  (m_t1 = m_t2)
#   m_t_rear_kg       each rear wheel mass              (m_t3 = m_t4)
#   j_pitch_kgm2      pitch inertia J_xz;  j_roll_kgm2 roll inertia J_yz;  j_yaw_kgm2 yaw J_xy
#   k_sz_*/c_sz_*     suspension vertical stiffness / damping per wheel (front, rear)
#   k_tz_*/c_tz       tyre vertical stiffness per wheel / tyre vertical damping (all wheels)
#   k_sy_*/c_sy_*     suspension lateral stiffness / damping per wheel
#   k_ty_*/c_ty       tyre lateral stiffness per wheel / tyre lateral damping
#   a1_m, a2_m        front / rear axle to centre of gravity (longitudinal)
#   b_m               wheel to centre of gravity (lateral, b1 = b2)
#   h_s_m             seat height above the centre of gravity
#   h_v_m             the paper's h_v (kept for completeness; unused by the linear model)
#   d_s_m, y_s_m      seat longitudinal / lateral offset from the centre of gravity
vehicles:
  sedan:
    label: sedan car
    m_s_kg: 1600
    m_t_front_kg: 80
    m_t_rear_kg: 80
    j_pitch_kgm2: 2000
    j_roll_kgm2: 560
    j_yaw_kgm2: 32000
    k_sz_front_kn_per_m: 50
    k_sz_rear_kn_per_m: 50
    c_sz_front_kns_per_m: 6.229
    c_sz_rear_kns_per_m: 2
    k_tz_front_kn_per_m: 192
    k_tz_rear_kn_per_m: 192
    c_tz_kns_per_m: 0.6
    k_sy_front_kn_per_m: 110
    k_sy_rear_kn_per_m: 110
    c_sy_front_kns_per_m: 6.229
    c_sy_rear_kns_per_m: 2
    k_ty_front_kn_per_m: 110
    k_ty_rear_kn_per_m: 110
    c_ty_kns_per_m: 0.6
    a1_m: 1.4
    a2_m: 1.7
    b_m: 0.72
    h_s_m: 0.3
    h_v_m: 0.72
    d_s_m: 0.9
    y_s_m: 0.9
  truck:
    label: light truck
    m_s_kg: 6500
    m_t_front_kg: 800
    m_t_rear_kg: 800
    j_pitch_kgm2: 9550
    j_roll_kgm2: 3030
    j_yaw_kgm2: 100000
    k_sz_front_kn_per_m: 250
    k_sz_rear_kn_per_m: 250
    c_sz_front_kns_per_m: 2.5
    c_sz_rear_kns_per_m: 2.5
    k_tz_front_kn_per_m: 175
    k_tz_rear_kn_per_m: 175
    c_tz_kns_per_m: 2.5
    k_sy_front_kn_per_m: 187.5
    k_sy_rear_kn_per_m: 187.5
    c_sy_front_kns_per_m: 1
    c_sy_rear_kns_per_m: 1
    k_ty_front_kn_per_m: 100
    k_ty_rear_kn_per_m: 100
    c_ty_kns_per_m: 1
    a1_m: 1.8
    a2_m: 2
    b_m: 1
    h_s_m: 0.4
    h_v_m: 1.65
    d_s_m: 1.5
    y_s_m: 0.4
  van:
    label: mini van
    m_s_kg: 6000
    m_t_front_kg: 800
    m_t_rear_kg: 700
    j_pitch_kgm2: 34000
    j_roll_kgm2: 2950
    j_yaw_kgm2: 12500
    k_sz_front_kn_per_m: 200
    k_sz_rear_kn_per_m: 225
    c_sz_front_kns_per_m: 3.85
    c_sz_rear_kns_per_m: 2.72
    k_tz_front_kn_per_m: 363
    k_tz_rear_kn_per_m: 422
    c_tz_kns_per_m: 3
    k_sy_front_kn_per_m: 300
    k_sy_rear_kn_per_m: 300
    c_sy_front_kns_per_m: 3.85
    c_sy_rear_kns_per_m: 2.72
    k_ty_front_kn_per_m: 120
    k_ty_rear_kn_per_m: 120
    c_ty_kns_per_m: 3
    a1_m: 3
    a2_m: 2.6
    b_m: 0.75
    h_s_m: 0.4
    h_v_m: 1.5
    d_s_m: 1.9
    y_s_m: 0.4
  bus:
    label: motor bus
    m_s_kg: 12190
    m_t_front_kg: 240
    m_t_rear_kg: 525
    j_pitch_kgm2: 79000
    j_roll_kgm2: 13000
    j_yaw_kgm2: 53000
    k_sz_front_kn_per_m: 126
    k_sz_rear_kn_per_m: 225
    c_sz_front_kns_per_m: 9.15
    c_sz_rear_kns_per_m: 18.3
    k_tz_front_kn_per_m: 750
    k_tz_rear_kn_per_m: 1500
    c_tz_kns_per_m: 2
    k_sy_front_kn_per_m: 50
    k_sy_rear_kn_per_m: 85
    c_sy_front_kns_per_m: 6
    c_sy_rear_kns_per_m: 6
    k_ty_front_kn_per_m: 300
    k_ty_rear_kn_per_m: 600
    c_ty_kns_per_m: 2
    a1_m: 1.8
    a2_m: 3.4
    b_m: 0.9
    h_s_m: 0.45
    h_v_m: 1.35
    d_s_m: 1.9
    y_s_m: 0.4
