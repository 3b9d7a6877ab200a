"""Music to dance motion: ChoreoNet's second stage.

A CAU sequence on a beat grid becomes continuous skeleton motion; transitions
between clips are filled by linear blending (the baseline) or the paper's
spatial-temporal inpainting model. Modules, by layer:

``rotations``   slerp and geodesic distance on unit quaternions (scipy ``Rotation``).
``clips``       each CAU's clip as joint rotations and root, with its beats (reads a dataset).
``sequence``    steps on the music's beats -> one motion: time-warp, root continuation, holds.
``blending``    the transition interface, slerp between the frames either side (``LinearBlend``), spans at junctions.
``junctions``   real junctions: consecutive clips of one recording in the clip table, held out by recording.
``transitions`` the methods compared by name: zero-velocity, slerp, blend (cross-fade), cubic, inpainting.
``cuts``        where to cut: a junction's span moved to where the poses either side agree (motion graphs).
``evaluate``    the real-junction table: L2Q, L2P, NPSS, geodesic, foot skating, end jumps per method and length.
``inpainting``  the spatial-temporal inpainting model (config dataclass, modules).
``train``       training windows from solved recordings, training, saved runs.
``metrics``     geodesic distance, L2Q, L2P, NPSS, beat alignment, foot sliding, velocity jumps (pure).
``fid``         the motion autoencoder whose features give FID, and the Frechet distance.
``music2quater`` the direct baseline: music features -> joint quaternions (a recurrent encoder-decoder).
``export``      BVH angles in each joint's own Euler order, continuous; the HTML player page (pure: return data).
``video``       the stick figure drawn frame by frame for ``--video`` (pure: yields frames).
``io``          the only module here that writes files.
``synthesize``  music -> CAU sequence -> motion -> files (``choreo synthesize``).

Conventions: quaternions are scipy's scalar-last ``(x, y, z, w)``; motion
arrays are ``(n_frames, n_joints, 4)`` local joint rotations and
``(n_frames, 3)`` root positions in the lab frame [mm], z up, as in
:mod:`choreo.dataset.mocap.skeleton`. Frame ``k`` of a dance sits at ``start_s + k / fps``
on the music's clock.
"""
