# The system of Khajehsaeid, Soltani & Azimirad (Biomimetics 2025, 10(1):37), Section 5.
# SI units, carried in every key's suffix. Pressures are GAUGE (Pa above atmosphere).

muscle:                      # Table 1 (every muscle of the arm)
  shear_modulus_pa: 217300.0 # Neo-Hookean μ
  inner_radius_m: 0.0027     # R_i
  outer_radius_m: 0.0047     # R_o
  braid_angle_deg: 67.0      # α0, measured from the hoop direction (23° from the axis)
  length_m: 0.185            # L, unpressurised rest length
  force_model: neo_hookean   # or gaylord (ideal braid, no rubber)

arm:                         # Table 2 (nominal values; "200 g" for L is read as 0.2 m)
  gravity_mps2: 9.81         # q measured from the downward vertical, G = +g ξ(q)
  links:
    - {length_m: 0.2, mass_kg: 0.3}   # inertia_kgm2 defaults to m L²/2, com_m to L/2
    - {length_m: 0.2, mass_kg: 0.3}

joints:                      # one antagonistic pair per joint, muscle order (right, left)
  - {spool_radius_m: 0.015}  # pre_contraction_m defaults to π r_s (Section 3.1)
  - {spool_radius_m: 0.015}
