"""Motion capture: C3D ingest, gaps, CAU clips, a Plug-in Gait skeleton, kinematic beats, exports.

Modules, by layer (pure: in-memory arrays in, arrays out):

``io``              the only mocap code that touches files: C3D read/write (ezc3d), BVH
                    text write/parse, HTML pictures.
``gaps``            gap runs, per-marker gap report, spline and rigid-body filling,
                    holding the nearest good frame (pure).
``skeleton``        the template's marker roles, markers -> segment frames, joint centres,
                    joint rotations (unit quaternions), forward kinematics (pure).
``bvh``             a solved skeleton as BVH data: lab -> BVH axes, Euler channels,
                    joint positions of parsed BVH (pure).
``beats``           kinematic beats: moments of sudden end-effector deceleration, and the
                    share of a clip's musical beats they hit (pure).
``assemble``        clips joined into one dance animation: time-warped to their steps,
                    continuous on the floor, blended at junctions (pure).
``plot``            plotly 3D animation figures (pure: returns a figure).
``roles``           a C3D file's markers in template role order: the mapping file,
                    gap filling by the template's rigid clusters.

Dataset operations (``choreo mocap ...`` calls these; each writes in one transaction):

``ingest``          C3D files into the dataset, their per-marker gap report, stored markers.
``clips``           CAU clips: add, edit, delete, their stored frames, clip-or-file targets,
                    the clip shown for a CAU.
``skeleton_store``  skeletons solved, stored as NPZ and reused while the file and settings match.
``clip_beats``      kinematic beats of clips, detected and stored with their beat hit share.
``export``          a clip's (or file's) motion as BVH, C3D or an HTML animation.

Coordinates are the C3D file's lab frame (Vicon: z up), in millimetres. Mocap
frame numbers follow :mod:`choreo.dataset.timebase` (0 = first stored frame).
"""
