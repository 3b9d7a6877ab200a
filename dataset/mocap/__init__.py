"""Motion capture: C3D ingest, gaps, CAU clips, a Plug-in Gait skeleton, kinematic beats, exports.

Modules, by layer:

``io``        the only mocap code that touches files: C3D read/write (ezc3d), BVH
              write/parse, HTML pictures.
``gaps``      gap runs, per-marker gap report, spline and rigid-body filling (pure).
``skeleton``  markers -> segment frames, joint centres, joint rotations (unit
              quaternions), forward kinematics (pure).
``beats``     kinematic beats: moments of sudden end-effector deceleration (pure).
``plot``      plotly 3D animation figures (pure: returns a figure).
``library``   dataset operations: ``choreo mocap ...`` calls these.

Coordinates are the C3D file's lab frame (Vicon: z up), in millimetres. Mocap
frame numbers follow :mod:`dataset.timebase` (0 = first stored frame).
"""
