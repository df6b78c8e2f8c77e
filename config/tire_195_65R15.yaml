# The real 195/65 R15 tire: seed Table 2.1 geometry, a band stiffer in its plane than in
# bending (E 40 MPa, E_b 5 MPa: a belt under a tread), pressurised sidewalls, inflation
# prestress, the gas state of the inflated cavity, boundary-layer losses and a contact
# patch set by the load over a 150 mm tread (docs/model.md 7-9; calibration in
# docs/validation.md). The default of the node, the CLI and `make demo`. A ROS 2
# parameters file, read by the node (--ros-args --params-file FILE) and by
# `tirecav --config FILE`. The key
# /**/spindle_loads matches the node in any namespace (/fl/spindle_loads, ...).
/**/spindle_loads:
  ros__parameters:
    tire:
      width: 0.195  # Tread band width L_T [m]
      tread_width: 0.15  # Width of the tread that touches the road, centred on the band (0: the whole band width tire.width) [m]
      outer_radius: 0.318  # Tread band (shell) radius a [m]
      rim_radius: 0.191  # Rim radius b (inner cavity wall) [m]
      thickness: 0.015  # Shell thickness h [m]
      spindle_offset: 0.05  # Axial distance d from the inboard bead to the spindle point [m]
      youngs_modulus: 40000000.0  # Shell Young's modulus E [Pa]
      bending_modulus: 5000000.0  # Bending modulus E_b of the band, D = E_b h^3 / (12 (1 - nu^2)): a belted band is far softer in bending than in its plane (0: E, the isotropic shell) [Pa]
      density: 1350.0  # Shell density [kg/m^3]
      loss_factor: 0.03  # Structural loss factor eta (E(1+i eta))
      poisson_ratio: 0.4  # Poisson ratio nu
      inflation_pressure: 220000.0  # Inflation (gauge) pressure: band prestress, sidewall stiffness, gas density [Pa]
      sidewall:
        model: membrane  # Sidewalls: none (band pinned at the beads, the seed) or membrane (pressurised sidewalls as a foundation, band edges free to move)
        bulge: 0.0375  # Axial bulge of each sidewall arc beyond the bead-to-belt chord [m]
        radial_stiffness: 100000.0  # Material radial stiffness of both sidewalls per unit circumference [N/m^2]
        tangential_stiffness: 20000.0  # Material tangential stiffness of both sidewalls per unit circumference [N/m^2]
    cavity:
      enabled: true  # Couple the air cavity (false: in vacuo tire)
      speed_of_sound: 0.0  # Speed of sound of the cavity gas (0: from cavity.temperature) [m/s]
      density: 0.0  # Density of the cavity gas (0: from cavity.temperature and tire.inflation_pressure) [kg/m^3]
      temperature: 293.15  # Temperature of the cavity gas [K]
      outer_radius: 0.0  # Outer cavity wall (inner liner) radius (0: band inner surface, tire.outer_radius - tire.thickness / 2) [m]
      boundary_layer_losses: true  # Viscous and thermal boundary-layer losses on the cavity walls (Kirchhoff)
      loaded_geometry: true  # Deformed tire: the cavity modes see the statically flattened band (split of p = 1)
    contact:
      mode: load  # How the static contact is stated: load (contact.static_load) or depth (contact.static_depth)
      static_load: 4000.0  # Static wheel load carried by the patch (contact.mode load) [N]
      static_depth: 0.01  # Static contact depth h_bar (tread deflection at the patch centre; contact.mode depth) [m]
      enabled: true  # Tire on the road (false: free tire driven by the point force)
      slope_input: false  # Deformed tire: take the effective road slope beta as the input road-slope (the road_slope topic; road features give F_x and M_y); builds the antisymmetric modes at rest as well, about twice the states
    excitation:
      axial_fraction: 0.5  # Axial position of the point force as a fraction of the width
      angle_deg: 0.0  # Angle of the point force from the contact-patch centre, about +y [deg]
    model:
      structure_fmax_hz: 1800.0  # Keep shell modes below this frequency [Hz]
      max_axial_order: 9  # Largest axial order m of shell modes
      max_circ_order: 45  # Largest circumferential order n of shell modes
      residual_axial_order: 2000  # Axial orders summed for the static (residual-flexibility) correction
      cavity_fmax_hz: 1500.0  # Keep acoustic cavity modes below this frequency [Hz]
      cavity_max_circ_order: 12  # Largest circumferential order p of cavity modes
      contact_points: 24  # Gauss points across the contact patch (circumferential)
    rolling:
      speed: 0.0  # Forward speed V: the tire turns at V over the effective rolling radius (band and cavity air in the space-fixed frame; 0: standstill) [m/s]
    output:
      rim_pressure_path: true  # Add the cavity pressure on the rim to the spindle wrench
      wheel_side: left  # Side of the car: right mirrors the tire across the x-z plane (fy, mx, mz negated)
    controls:
      secondary_cavities:
        enabled: false  # Rim-mounted secondary cavities (tubes with screens) active
        angles_deg: [0.0, 90.0]  # Tube mouth angles th_j0 on the wheel, from the patch centre at wheel angle 0 [deg]
        axial_fraction: 0.5  # Axial position of the tube mouths as a fraction of the width
        length: 0.368  # Tube length L_j (closed far end) [m]
        radius: 0.02  # Tube cross-section radius r_j [m]
        modes: 4  # Acoustic modes kept per tube
        screen:
          model: resistive  # Screen impedance model at the tube mouth
          resistance_rho_c: 0.02  # Resistive screen: resistance as a fraction of rho c
          thickness: 0.00075  # Perforate screen thickness t [m]
          hole_radius: 0.00075  # Perforate screen hole radius [m]
          open_area: 0.2  # Perforate screen open-area ratio (POA)
      acoustic_damping:
        enabled: false  # Acoustic damping screens in the cavity active
        loss_factor: 0.03  # Acoustic loss factor of the cavity modes with damping screens
    wheel_joint: wheel_joint  # Name of the wheel joint in sensor_msgs/JointState
    frame_id: wheel_hub  # frame_id of the published wrench
    max_gap_s: 0.05  # Largest input interval integrated; longer gaps reset the state [s]
    qos_depth: 1000  # History depth of the input and output topics
    qos_history: keep_last  # History of the input and output topics: keep_last (qos_depth samples, the oldest overwritten) or keep_all (a full reader holds its reliable writer back)
    variant_cache_dir: ""  # Folder of the on-disk store of built control variants, shared by every node of the same tire (empty: $ROS_HOME/tirecav/variants)
    variants_before_subscribing: false  # Build every control variant (one build per core) before the road_height subscription exists, instead of in the background while the node streams
    diagnostics_period_s: 1.0  # Period of /diagnostics [s]
    reduction:
      fmax_hz: 1000.0  # Keep state-space modes below this frequency (plus the static correction) [Hz]
      angle_step_deg: 15.0  # Wheel-angle grid of the precomputed rotating-tube models [deg]
      speed_step_kmh: 5.0  # Speed grid of the precomputed rolling models (a speed from joint_states takes the nearest multiple, or rolling.speed itself) [km/h]
