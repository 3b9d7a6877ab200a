"""A CAU sequence on the music's beats -> one continuous skeleton motion.

For each step with a clip (:mod:`choreo.baselines.motion.clips`):

1. **time warp**: output frame times in the step map piecewise linearly onto
   the clip's frames so that clip beat ``i`` (its anchor frame) lands on the
   music's beat ``i`` of the step and the clip's last frame on the step's end;
   rotations are read by slerp between neighbouring frames, the root by lerp;
2. **root continuation**: the clip is turned about the vertical axis through
   its first root position and moved on the floor so that its root starts
   where, and facing the way, the previous clip's root ended (heights are the
   clip's own: the floor is z = 0);
3. **holds**: NIL waits, HOLD/START and CAUs without a usable clip hold the
   pose the dance is in (before the first clip: that clip's first pose).

Frame ``k`` of the result sits at ``start_s + k / fps``; a step owns the frames
whose times fall in ``[start_s, end_s)`` of its beats. Junctions are the first
frames of clip steps that follow a step with motion or a hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.baselines.motion.clips import ClipLibrary, ClipMotion, MotionError
from choreo.baselines.motion.rotations import about_z, slerp, slerp_track, yaw_rad
from choreo.dataset.mocap.skeleton import SkeletonMotion, forward_kinematics
from choreo.dataset.music.placement import grid_beat_times


@dataclass(frozen=True)
class StepTiming:
    """One step of the dance on the music's clock."""

    cau: str
    beat_times_s: np.ndarray  # (n_beats + 1,) the step's beats and its end [s]

    @property
    def start_s(self) -> float:
        return float(self.beat_times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.beat_times_s[-1])


@dataclass(frozen=True, kw_only=True)
class DanceMotion:
    """A dance as skeleton motion on the music's clock."""

    joints: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_mm: np.ndarray  # (n_joints, 3) [mm]
    local_quat: np.ndarray  # (n_frames, n_joints, 4)
    root_position_mm: np.ndarray  # (n_frames, 3) [mm]
    fps: float  # [frames/s]
    start_s: float  # music time of frame 0 [s]
    step_of_frame: np.ndarray  # (n_frames,) index of the step each frame belongs to
    junctions: tuple[int, ...]  # frames where a clip starts after other motion
    clip_steps: tuple[bool, ...]  # per step: True when a clip moved it (False: held)
    notes: tuple[str, ...] = ()  # what was held instead of moved, and why

    @property
    def n_frames(self) -> int:
        return int(self.local_quat.shape[0])

    def joint_centres_mm(self) -> np.ndarray:
        """(n_frames, n_joints, 3) [mm] by forward kinematics."""
        return forward_kinematics(self.parents, self.offsets_mm, self.local_quat, self.root_position_mm)

    def skeleton_motion(self) -> SkeletonMotion:
        return SkeletonMotion(
            self.joints,
            self.parents,
            self.offsets_mm,
            self.local_quat,
            self.root_position_mm,
            self.joint_centres_mm(),
            float(self.fps),
            (),
        )

    def with_motion(self, local_quat: np.ndarray, root_position_mm: np.ndarray) -> "DanceMotion":
        return DanceMotion(
            joints=self.joints,
            parents=self.parents,
            offsets_mm=self.offsets_mm,
            local_quat=local_quat,
            root_position_mm=root_position_mm,
            fps=self.fps,
            start_s=self.start_s,
            step_of_frame=self.step_of_frame,
            junctions=self.junctions,
            clip_steps=self.clip_steps,
            notes=self.notes,
        )


def step_timings(steps: list[tuple[str, int]], grid_s: np.ndarray, start_beat: int) -> list[StepTiming]:
    """Steps ``(CAU, n_beats)`` laid end to end on a beat grid from ``start_beat``; beyond the grid at its median
    period."""
    g = np.asarray(grid_s, dtype=np.float64)
    if g.size < 2:
        raise MotionError(f"a beat grid needs at least 2 beats, got {g.size}")

    def at(b: int) -> float:
        return float(g[b]) if 0 <= b < g.size else float(grid_beat_times(g, np.array([b]))[0])

    out, b = [], int(start_beat)
    for cau, n in steps:
        if n < 1:
            raise MotionError(f"step {cau} lasts {n} beats; every step lasts at least one")
        out.append(StepTiming(cau, np.array([at(b + i) for i in range(n + 1)])))
        b += n
    return out


def warp_frames(clip: ClipMotion, beat_times_s: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Fractional clip frames shown at music times ``times_s``: clip beat i at ``beat_times_s[i]``, the last frame at
    the end.

    ``beat_times_s`` (n_beats + 1,) are the step's beats and its end; ``times_s``
    lie in [beat_times_s[0], beat_times_s[-1]].
    """
    nb = len(beat_times_s) - 1
    anchors = clip.beat_frames
    if anchors.size != nb:
        # the step lasts other beats than the clip: spread the clip evenly over the step
        anchors = np.arange(nb) * ((clip.n_frames - 1) / nb)
    src = np.append(anchors, clip.n_frames - 1.0)
    return np.interp(times_s, beat_times_s, src)


def continue_root(
    root_mm: np.ndarray, root_quat: np.ndarray, to_xy_mm: np.ndarray | None, to_yaw_rad: float | None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Turn and move a clip's root so it starts at ``to_xy_mm`` facing ``to_yaw_rad``; returns (positions, root quats,
    turn [rad]).

    ``root_mm`` (n, 3), ``root_quat`` (n, 4). The turn is about the vertical
    axis through the clip's first root position; heights are kept.
    """
    if to_xy_mm is None or to_yaw_rad is None:
        return root_mm.copy(), root_quat.copy(), 0.0
    turn = float(to_yaw_rad - yaw_rad(root_quat[:1])[0])
    rz = about_z(turn)
    p0 = root_mm[0]
    pos = rz.apply(root_mm - p0) + p0
    pos[:, :2] += np.asarray(to_xy_mm, dtype=np.float64) - p0[:2]
    quat = (rz * Rotation.from_quat(root_quat)).as_quat()
    return pos, quat, turn


def assemble(steps: list[StepTiming], library: ClipLibrary, fps: float | None = None) -> DanceMotion:
    """The dance's motion at ``fps`` (default: the clips' frame rate); see the module docstring."""
    if not steps:
        raise MotionError("the sequence has no step to move")
    fps = float(fps or library.frame_rate_hz)
    if not fps > 0:
        raise MotionError(f"output frame rate must be positive, got {fps}")
    t0, t1 = steps[0].start_s, steps[-1].end_s
    n = max(1, int(np.ceil((t1 - t0) * fps - 1e-9)))
    times = t0 + np.arange(n) / fps
    starts = np.array([s.start_s for s in steps])
    owner = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(steps) - 1)
    J = len(library.joints)
    quat = np.empty((n, J, 4))
    root = np.empty((n, 3))
    first = next((library.clips[s.cau] for s in steps if s.cau in library.clips), None)
    if first is None:
        missing = sorted({s.cau for s in steps})
        raise MotionError(
            f"no step of the sequence has a clip (CAUs {missing[:10]}{' ...' if len(missing) > 10 else ''})"
        )
    pose_q, pose_p = first.local_quat[0], first.root_position_mm[0]  # the pose held until something moves
    end_xy, end_yaw = None, None
    junctions, moved = [], []
    held_for: dict[str, int] = {}
    prev_any = False
    for i, s in enumerate(steps):
        frames = np.flatnonzero(owner == i)
        clip = library.clips.get(s.cau)
        if clip is None:
            moved.append(False)
            if s.cau not in ("NIL", "HOLD", "START"):
                held_for[s.cau] = held_for.get(s.cau, 0) + 1
            quat[frames], root[frames] = pose_q, pose_p
            prev_any = prev_any or frames.size > 0
            continue
        moved.append(True)
        # sample the warped clip at the step's frames and once at its end, the state the next step continues from
        ft = np.append(times[frames], s.end_s)
        src = warp_frames(clip, s.beat_times_s, ft)
        q = slerp_track(clip.local_quat, src)
        p = np.stack([np.interp(src, np.arange(clip.n_frames), clip.root_position_mm[:, k]) for k in range(3)], axis=1)
        p, q[:, 0], _ = continue_root(p, q[:, 0], end_xy, end_yaw)
        if frames.size:
            if prev_any:
                junctions.append(int(frames[0]))
            quat[frames], root[frames] = q[:-1], p[:-1]
            prev_any = True
        pose_q, pose_p = q[-1], p[-1]
        end_xy, end_yaw = p[-1, :2], float(yaw_rad(q[-1:, 0])[0])
    notes = tuple(
        f"{cau}: no usable clip ({library.problems.get(cau, 'not in the clip library')}); the pose is held over its "
        f"{k} step{'s' if k > 1 else ''}"
        for cau, k in sorted(held_for.items())
    )
    return DanceMotion(
        joints=library.joints,
        parents=library.parents,
        offsets_mm=library.offsets_mm,
        local_quat=quat,
        root_position_mm=root,
        fps=fps,
        start_s=t0,
        step_of_frame=owner,
        junctions=tuple(junctions),
        clip_steps=tuple(moved),
        notes=notes,
    )


def resample(d: DanceMotion, fps: float) -> DanceMotion:
    """The same dance at another frame rate: rotations by slerp, the root by lerp, on the music's clock."""
    if not fps > 0:
        raise MotionError(f"output frame rate must be positive, got {fps}")
    if fps == d.fps:
        return d
    duration = d.n_frames / d.fps
    n = max(1, int(np.ceil(duration * fps - 1e-9)))
    src = np.arange(n) * (d.fps / fps)
    q = slerp_track(d.local_quat, src)
    p = np.stack([np.interp(src, np.arange(d.n_frames), d.root_position_mm[:, k]) for k in range(3)], axis=1)
    owner = d.step_of_frame[np.clip(np.floor(src + 1e-9).astype(int), 0, d.n_frames - 1)]
    junctions = tuple(sorted({int(np.ceil(j * fps / d.fps - 1e-9)) for j in d.junctions if j * fps / d.fps < n}))
    return DanceMotion(
        joints=d.joints,
        parents=d.parents,
        offsets_mm=d.offsets_mm,
        local_quat=q,
        root_position_mm=p,
        fps=float(fps),
        start_s=d.start_s,
        step_of_frame=owner,
        junctions=junctions,
        clip_steps=d.clip_steps,
        notes=d.notes,
    )


def blend_pose(qa: np.ndarray, qb: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Slerp poses ``qa`` -> ``qb`` (J, 4) at weights ``w`` (n,): (n, J, 4)."""
    return slerp(qa[None], qb[None], np.asarray(w)[:, None])
