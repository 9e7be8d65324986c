# The reference study's numbers, in SI units: the one place they are written down.
# Source: Cai, Chen & Rote, "Dynamics and Controls in Maglev Systems", ANL-92/43 (1992).
# Every module, node default and test reads these through maglev_sim.parameters.

vehicle:                      # Table 2: TR06 vertical dynamics, one magnet/bogie + one car body
  primary_mass: 3.20e4        # m_p [kg]   magnet + bogie (primary suspension mass)
  secondary_mass: 2.92e4      # m_s [kg]   car body (secondary suspension mass)
  primary_damping: 1.13e6     # c_p [N s/m]
  secondary_damping: 8.80e4   # c_s [N s/m]
  primary_stiffness: 6.18e7   # k_p [N/m]
  secondary_stiffness: 7.37e5 # k_s [N/m]

primary_control:              # Section 3.5, Fig. 32: lag-lead on the magnet's absolute position y_p
  gain: 2.7e8                 # K [N/m]  (the study prints "N": a unit slip, see docs/study-notes.md)
  zero: 5.0                   # a [1/s]  zero of (s + a)/(s + b)
  pole: 120.0                 # b [1/s]  pole of (s + a)/(s + b)

secondary_control:            # Section 3.6: skyhook damping on the body's absolute velocity
  skyhook_damping: 8.8e4      # c_sky [N s/m] (the study calls it k_s and prints "N s")

roughness:                    # Eq. 44: S(w) = A v / w^2
  amplitude: 1.0e-6           # A [m]    (study range 0.6e-6 ... 20e-6 m)
  speed: 100.0                # v [m/s]

passive_adjustment_poles:     # Table 3, "Passive Adjustments": the 2-DOF poles to place [1/s]
  - [-3.024, 4.027]
  - [-22.02, 37.93]

guideway:                     # Table 1 (Sec. 2.5): flexible guideway span, Bernoulli-Euler beam (maglev_sim.guideway)
  span_length: 25.0           # L [m]      one span (a two-span beam is 2 L long)
  bending_stiffness: 7.16e9   # EI [N m^2]
  mass_per_length: 1.82e3     # m [kg/m]
  modal_damping: 0.03         # zeta_n [-] 3 % of critical, every mode
  n_modes: 5                  # modes per beam (Sec. 2.4: five suffice below 500 km/h)

vehicle_sets:                 # further vehicles; "table2" is the `vehicle:` section above (per car)
  table1:                     # Section 2.5, Table 1: the multicar vehicle, values per magnet / per link of a car
                              # with N = 8 magnets (the study's N for every Table 1 run). Table 1 prints
                              # k_p = 1.45e4, k_s = k_v = 2.26e4 N/m; CORRECTED here to k_p = 1.45e7,
                              # k_s = k_v = 2.26e5 N/m (the printed ones sag the magnet 4.6 m, the body 2.5 m).
                              # Evidence and the other readings: docs/study-notes.md, "Table 1: the Section 2 vehicle".
    values_per: magnet        # Eqs. 1-5: m_p, c_p, k_p per magnet; c_s, k_s per secondary link; m_s per car
    reference_magnets: 8      # ... of a car with N = 8; other N keep the car's totals (scaled 8/N, Figs. 6-8)
    car_length: 25.0          # l [m] vehicle (car) length
    primary_mass: 1016.0      # m_p [kg] magnet mass, per magnet (as printed)
    secondary_mass: 45700.0   # m_s [kg] car body mass, per car (as printed)
    primary_damping: 3.45e4   # c_p [N s/m] per magnet (as printed): zeta_p = 0.142 with the k_p below
    secondary_damping: 2.15e4 # c_s [N s/m] per link (as printed): zeta_s = N c_s/(2 m_s w_s) = 0.30 at N = 8
    primary_stiffness: 1.45e7 # k_p [N/m] per magnet, CORRECTED (printed 1.45e4): 19.0 Hz, 4.6 mm under its load share
    secondary_stiffness: 2.26e5  # k_s [N/m] per link, CORRECTED (printed 2.26e4): w_s = sqrt(N k_s/m_s) = 1.00 Hz at N = 8
    intercar_stiffness: 2.26e5   # k_v [N/m] CORRECTED with k_s (printed 2.26e4, the same entry as k_s); least certain
    intercar_damping: 0.0        # c_v [N s/m] (as printed)
  section25:                  # Section 2.5 (Figs. 3-5): the nondimensional 2-DOF vehicle (M = N = 1), built from the
                              # run's beam: m_p, m_s, k_p, k_s, c_p, c_s follow from its m, L, EI (omega_1)
    values_per: car
    car_length: 25.0          # l [m] (one magnet: only the spacing of cars depends on it)
    built_from_beam:
      mass_ratio: 0.5             # (m_p + m_s) / (m L)
      primary_secondary: 0.1      # m_p / m_s
      beam_primary: 0.3           # omega_1 / omega_p
      secondary_primary: 0.25     # omega_s / omega_p
      primary_damping_ratio: 0.10     # zeta_p = c_p / (2 m_p omega_p)
      secondary_damping_ratio: 0.25   # zeta_s = c_s / (2 m_s omega_s)
      modal_damping: 0.02         # zeta_n of the beam: the run's modal_damping unless given
