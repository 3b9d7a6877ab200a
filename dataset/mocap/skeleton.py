"""Markers to a joint-rotation skeleton (Plug-in Gait full body), and forward kinematics.

Pure functions on marker arrays ``(n_frames, n_markers, 3)`` [mm] in the lab
frame of the C3D file (z up). Rotations are scipy ``Rotation`` objects; stored
quaternions are unit quaternions in scipy's scalar-last order ``(x, y, z, w)``.

Segment frames
    Every segment frame is right-handed with x forward, y left and z up when the
    subject stands in the anatomical position facing +x (ISB-like, as Vicon's
    Plug-in Gait). Built from its marker cluster, in :func:`solve`:

    =========  ======================================================================
    pelvis     origin mid-ASIS; y along RASI->LASI; x from mid-PSIS to mid-ASIS
    thigh      origin KJC; z KJC->HJC; y lateral (left side) from KJC to KNE
    shank      origin AJC; z AJC->KJC; y from AJC towards ANK
    foot       origin AJC; x HEE->TOE; y from TOE towards MT5 (lateral)
    thorax     z mid(T10,STRN)->mid(C7,CLAV); x mid(C7,T10)->mid(CLAV,STRN)
    head       x mid(LBHD,RBHD)->mid(LFHD,RFHD); y mid(R*HD)->mid(L*HD)
    upper arm  z EJC->SJC; y from EJC towards ELB
    forearm    z WJC->EJC; y along WRB->WRA (radial = lateral in anatomical position)
    hand       z FIN->WJC; y along WRB->WRA
    =========  ======================================================================

    The hand has one marker (FIN) besides the wrist bar, so its axial rotation
    follows the forearm: the wrist solves flexion and deviation, no twist.

    "y lateral" is +y on the left side and -y on the right (the right side's
    lateral direction is -y), so both sides share one convention.

Joint centres
    * Hip: Harrington et al. (2007), "Prediction of the hip joint centre in adults,
      children, and patients with cerebral palsy based on magnetic resonance
      imaging", J Biomech 40:595-602, regression on pelvis width PW (inter-ASIS)
      and depth PD (mid-ASIS to mid-PSIS): x = -0.24 PD - 9.9, z = -0.30 PW - 10.9,
      y = +-(0.33 PW + 7.3) mm in the pelvis frame. PW and PD are the subject's
      medians over the take, so the hip centres are fixed in the pelvis.
      (The release's older Plug-in Gait labels LFWT/RFWT/LBWT/RBWT are LASI/RASI/LPSI/RPSI.)
    * Knee, ankle: Plug-in Gait's chord function: the centre lies at
      (joint width / 2 + marker radius) from the lateral marker (KNE, ANK), in
      the plane of the proximal centre, the wand marker (THI, SHN) and the
      lateral marker, with a right angle at the centre.
    * Elbow: the same distance from ELB along the hinge axis, solved exactly from
      SJC, WJC and ELB (:func:`elbow_centre`). Joint widths come from
      :class:`SolveSettings` (the release has no subject measurements).
    * Shoulder: the SHO marker moved (shoulder offset + marker radius) down the
      thorax z axis (a simplification of Plug-in Gait's clavicle-based offset).
    * Wrist: mid-point of WRA and WRB.

Skeleton
    20 joints (:data:`JOINTS`), each with a parent and a rest offset in its
    parent's segment frame; a joint's rotation is its own segment's orientation
    relative to the parent's, ``q_j = R_parent^-1 R_segment``; the root (``Hips``,
    mid-point of the hip centres) carries the pelvis orientation and the root
    translation. Rest offsets are the take's medians of each joint centre in its
    parent's frame, i.e. the subject's bone lengths; forward kinematics
    (:func:`forward_kinematics`) with them reproduces the solved joint centres up
    to the soft-tissue and joint-model variation the median cannot follow
    (:func:`fk_error_mm` measures it). The rest pose (all rotations identity) is
    the anatomical standing pose, arms hanging.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from choreo.dataset.mocap.gaps import FillSettings

SOLVER = "plug-in-gait/1"

PLUG_IN_GAIT_ROLES: tuple[str, ...] = tuple(
    "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC LSHO LUPA LELB LFRM LWRA LWRB LFIN "
    "RSHO RUPA RELB RFRM RWRA RWRB RFIN LFWT RFWT LBWT RBWT LTHI LKNE LSHN LANK LHEE LTOE LMT5 "
    "RTHI RKNE RSHN RANK RHEE RTOE RMT5".split()
)
"""Marker roles of the template: the release's 41 Plug-in Gait markers."""

ROLE_ALIASES: dict[str, str] = {
    "LASI": "LFWT",
    "RASI": "RFWT",
    "LPSI": "LBWT",
    "RPSI": "RBWT",
    "LTIB": "LSHN",
    "RTIB": "RSHN",
    "LWRIST": "LWRA",
}
"""Labels of the current Plug-in Gait naming that play a template role under another name."""

PELVIS_ROLES = ("LFWT", "RFWT", "LBWT", "RBWT")

RIGID_CLUSTERS: tuple[tuple[str, ...], ...] = (
    ("LFHD", "RFHD", "LBHD", "RBHD"),
    ("C7", "T10", "CLAV", "STRN", "RBAC"),
    ("LFWT", "RFWT", "LBWT", "RBWT"),
    ("LANK", "LHEE", "LTOE", "LMT5"),
    ("RANK", "RHEE", "RTOE", "RMT5"),
)
"""Marker groups that move (nearly) as one rigid body: donors for rigid-body gap filling."""


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str | None
    segment: str | None  # segment whose orientation this joint's rotation gives; None for an end site
    needs: tuple[str, ...]  # marker roles its position and rotation depend on (for messages)


_LEG = ("FWT", "BWT")


def _side(s: str) -> tuple[Joint, ...]:
    o = "R" if s == "L" else "L"
    pelvis = tuple(f"{x}{m}" for x in (s, o) for m in _LEG)
    return (
        Joint(f"{s}Hip", "Hips", f"{s}thigh", (*pelvis, f"{s}THI", f"{s}KNE")),
        Joint(f"{s}Knee", f"{s}Hip", f"{s}shank", (*pelvis, f"{s}KNE", f"{s}THI", f"{s}SHN", f"{s}ANK")),
        Joint(
            f"{s}Ankle",
            f"{s}Knee",
            f"{s}foot",
            (f"{s}KNE", f"{s}THI", f"{s}ANK", f"{s}SHN", f"{s}HEE", f"{s}TOE", f"{s}MT5"),
        ),
        Joint(f"{s}Toe", f"{s}Ankle", None, (f"{s}TOE",)),
    )


def _arm(s: str) -> tuple[Joint, ...]:
    thorax = ("C7", "T10", "CLAV", "STRN")
    return (
        Joint(f"{s}Shoulder", "Spine", f"{s}upperarm", (*thorax, f"{s}SHO", f"{s}UPA", f"{s}ELB")),
        Joint(
            f"{s}Elbow", f"{s}Shoulder", f"{s}forearm", (*thorax, f"{s}SHO", f"{s}UPA", f"{s}ELB", f"{s}WRA", f"{s}WRB")
        ),
        Joint(f"{s}Wrist", f"{s}Elbow", f"{s}hand", (f"{s}WRA", f"{s}WRB", f"{s}FIN")),
        Joint(f"{s}Hand", f"{s}Wrist", None, (f"{s}FIN",)),
    )


JOINTS: tuple[Joint, ...] = (
    Joint("Hips", None, "pelvis", PELVIS_ROLES),
    *_side("L"),
    *_side("R"),
    Joint("Spine", "Hips", "thorax", ("C7", "T10", "CLAV", "STRN")),
    Joint("Neck", "Spine", "head", ("C7", "CLAV", "LFHD", "RFHD", "LBHD", "RBHD")),
    Joint("Head", "Neck", None, ("LFHD", "RFHD", "LBHD", "RBHD")),
    *_arm("L"),
    *_arm("R"),
)
"""The skeleton, parents before children."""

JOINT_NAMES = tuple(j.name for j in JOINTS)
PARENTS: tuple[int, ...] = tuple(-1 if j.parent is None else JOINT_NAMES.index(j.parent) for j in JOINTS)


def _parent_segment(j: Joint) -> str:
    """The segment of ``j``'s parent joint: a parent is never an end site, so it has one."""
    seg = JOINTS[JOINT_NAMES.index(j.parent)].segment if j.parent is not None else None
    if seg is None:
        raise ValueError(f"joint {j.name}: its parent {j.parent} has no segment (a root or an end site)")
    return seg


@dataclass(frozen=True)
class SolveSettings:
    """Subject measurements and limits of the solve. Defaults are adult Plug-in Gait values."""

    marker_diameter_mm: float = 14.0
    knee_width_mm: float = 100.0
    ankle_width_mm: float = 70.0
    elbow_width_mm: float = 70.0
    shoulder_offset_mm: float = 40.0
    fill: FillSettings = field(default_factory=FillSettings)

    def signature(self, mapping: dict[str, str] | None = None) -> str:
        """Every input that changes the result except the markers: solver version, settings, mapping."""
        return json.dumps({"solver": SOLVER, "settings": asdict(self), "mapping": mapping or {}}, sort_keys=True)

    def settings_hash(self, mapping: dict[str, str] | None = None) -> str:
        return hashlib.sha256(self.signature(mapping).encode()).hexdigest()[:16]


class TemplateError(ValueError):
    """The markers do not fit the template (and no mapping says how they do)."""


def resolve_roles(
    labels: tuple[str, ...] | list[str], mapping: dict[str, str] | None = None, source: str = ""
) -> dict[str, int]:
    """Template role -> marker column. Raises :class:`TemplateError` when no template matches.

    Without ``mapping``, labels are the roles (or their :data:`ROLE_ALIASES`); the
    template matches when all four pelvis markers and at least half of the roles
    are present. ``mapping`` (role -> label) names the user's markers explicitly.
    """
    where = f"{source}: " if source else ""
    index = {lab: i for i, lab in enumerate(labels)}
    if mapping is not None:
        unknown = sorted(set(mapping) - set(PLUG_IN_GAIT_ROLES))
        if unknown:
            raise TemplateError(
                f"{where}mapping names roles {unknown} that the Plug-in Gait template does not have; its roles are "
                f"{list(PLUG_IN_GAIT_ROLES)}"
            )
        absent = sorted(lab for lab in mapping.values() if lab not in index)
        if absent:
            raise TemplateError(
                f"{where}mapping names markers {absent} that are not in the file (it has {list(labels)})"
            )
        roles = {r: index[lab] for r, lab in mapping.items()}
    else:
        roles = {}
        for lab, i in index.items():
            r = ROLE_ALIASES.get(lab, lab)
            if r in PLUG_IN_GAIT_ROLES:
                roles.setdefault(r, i)
    missing_pelvis = [r for r in PELVIS_ROLES if r not in roles]
    if missing_pelvis or len(roles) < len(PLUG_IN_GAIT_ROLES) / 2:
        raise TemplateError(
            f"{where}no skeleton template matches these markers: the Plug-in Gait full-body template needs its 41 "
            "markers "
            f"(at least the pelvis {list(PELVIS_ROLES)} and half of the rest); found {len(roles)} of them"
            + (f", pelvis lacks {missing_pelvis}" if missing_pelvis else "")
            + f". Markers in the file: {list(labels)[:12]}{' ...' if len(labels) > 12 else ''}. "
            'Write a mapping file, a JSON object {"<role>": "<your label>", ...}, and pass it with --mapping'
        )
    return roles


def role_array(positions_mm: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """(n_frames, 41, 3) [mm] in template role order; NaN columns for roles the file lacks."""
    out = np.full((positions_mm.shape[0], len(PLUG_IN_GAIT_ROLES), 3), np.nan)
    for k, r in enumerate(PLUG_IN_GAIT_ROLES):
        if r in roles:
            out[:, k] = positions_mm[:, roles[r]]
    return out


# -- geometry helpers (vectorised over frames) --------------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.where(n > 1e-9, n, np.nan)


def _frame(primary: np.ndarray, hint: np.ndarray, kind: str) -> np.ndarray:
    """(n, 3, 3) rotation matrices, columns = segment x, y, z axes in the lab.

    ``kind`` names the primary axis and the axis the hint approximates: 'zx', 'zy', 'yx', 'xy'.
    """
    a = _unit(primary)
    if kind == "zx":  # z exact, x near hint
        z = a
        y = _unit(np.cross(z, hint))
        x = np.cross(y, z)
    elif kind == "zy":  # z exact, y near hint
        z = a
        x = _unit(np.cross(hint, z))
        y = np.cross(z, x)
    elif kind == "yx":  # y exact, x near hint
        y = a
        z = _unit(np.cross(hint, y))
        x = np.cross(y, z)
    elif kind == "xy":  # x exact, y near hint
        x = a
        z = _unit(np.cross(x, hint))
        y = np.cross(z, x)
    else:
        raise ValueError(kind)
    return np.stack([x, y, z], axis=-1)


def chord(proximal: np.ndarray, wand: np.ndarray, lateral: np.ndarray, distance_mm: float) -> np.ndarray:
    """Plug-in Gait chord function: joint centre at ``distance_mm`` from the lateral marker.

    The centre J lies in the plane (proximal, wand, lateral) with a right angle
    proximal-J-lateral, on the far side of the proximal-lateral line from the wand
    (the wand marker sits on the lateral surface). Arrays are (n, 3) [mm].
    """
    u = _unit(proximal - lateral)
    length = np.linalg.norm(proximal - lateral, axis=-1, keepdims=True)
    w = wand - lateral
    v = -_unit(w - np.sum(w * u, axis=-1, keepdims=True) * u)
    with np.errstate(invalid="ignore"):
        cos = np.clip(distance_mm / length, -1.0, 1.0)
    return lateral + distance_mm * (cos * u + np.sqrt(1.0 - cos**2) * v)


def elbow_centre(sjc: np.ndarray, elb: np.ndarray, wjc: np.ndarray, distance_mm: float, sign: float) -> np.ndarray:
    """Elbow joint centre (n, 3) [mm] from the shoulder and wrist centres and the ELB marker.

    The elbow is a hinge: SJC, EJC and WJC span the arm plane, and ELB (lateral
    epicondyle) sits ``distance_mm`` from EJC along the plane's normal, the
    flexion axis. So the axis n is the unit vector normal to SJC->WJC with
    (ELB - SJC) . n = distance_mm: two solutions, mirror images about the plane
    (SJC, WJC, ELB), which coincide when the arm is straight. The one taken
    bends the elbow in flexion (forearm in front of the upper arm), because the
    elbow hyperextends by a few degrees at most. ``sign`` is +1 on the left
    (lateral = +y) and -1 on the right.
    """
    a = _unit(wjc - sjc)
    e = elb - sjc
    e_perp = e - np.sum(e * a, axis=-1, keepdims=True) * a
    rho = np.linalg.norm(e_perp, axis=-1, keepdims=True)
    eh = _unit(e_perp)
    b = np.cross(a, eh)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.clip(distance_mm / rho, -1.0, 1.0)
    sin = np.sqrt(1.0 - cos**2)
    ejcs, scores = [], []
    for s in (1.0, -1.0):
        n = cos * eh + s * sin * b
        ejc = elb - distance_mm * n
        z = _unit(sjc - ejc)
        x = np.cross(sign * n, z)  # the upper arm's forward axis for this candidate
        ejcs.append(ejc)
        scores.append(np.sum(_unit(wjc - ejc) * x, axis=-1))
    take = scores[1] > scores[0]
    return np.where(take[:, None], ejcs[1], ejcs[0])


def harrington_hip_mm(pelvis_width_mm: float, pelvis_depth_mm: float) -> np.ndarray:
    """(2, 3) left and right hip centres in the pelvis frame (x fwd, y left, z up) [mm]; Harrington 2007."""
    x = -0.24 * pelvis_depth_mm - 9.9
    z = -0.30 * pelvis_width_mm - 10.9
    y = 0.33 * pelvis_width_mm + 7.3
    return np.array([[x, y, z], [x, -y, z]])


# -- the solve -----------------------------------------------------------------------


@dataclass(frozen=True)
class SkeletonMotion:
    """A solved (or synthetic) skeleton over ``n_frames`` frames; NaN where not solved."""

    joints: tuple[str, ...]
    parents: tuple[int, ...]  # -1 for the root
    offsets_mm: np.ndarray  # (n_joints, 3) rest offset from the parent, parent segment frame [mm]
    local_quat: (
        np.ndarray
    )  # (n_frames, n_joints, 4) rotation relative to the parent, (x, y, z, w); identity at end sites
    root_position_mm: np.ndarray  # (n_frames, 3) root joint (Hips) in the lab [mm]
    joint_centres_mm: np.ndarray  # (n_frames, n_joints, 3) solved joint centres in the lab [mm]
    frame_rate_hz: float
    unsolved: tuple[str, ...] = ()  # what could not be solved and why

    @property
    def n_frames(self) -> int:
        return int(self.local_quat.shape[0])

    @property
    def is_end_site(self) -> tuple[bool, ...]:
        has_child = set(p for p in self.parents if p >= 0)
        return tuple(i not in has_child for i in range(len(self.joints)))

    def heading_deg(self) -> np.ndarray:
        """(n_frames,) the root's heading: azimuth of the pelvis x axis in the lab xy plane [deg]."""
        q = self.local_quat[:, 0]
        ok = np.isfinite(q).all(axis=1)
        out = np.full(self.n_frames, np.nan)
        if ok.any():
            fwd = Rotation.from_quat(q[ok]).apply([1.0, 0.0, 0.0])
            out[ok] = np.degrees(np.arctan2(fwd[:, 1], fwd[:, 0]))
        return out

    def slice(self, start: int, end: int) -> "SkeletonMotion":
        return SkeletonMotion(
            self.joints,
            self.parents,
            self.offsets_mm,
            self.local_quat[start:end],
            self.root_position_mm[start:end],
            self.joint_centres_mm[start:end],
            self.frame_rate_hz,
            self.unsolved,
        )


def _to_rotation(m: np.ndarray) -> tuple[Rotation, np.ndarray]:
    """Rotation of each (3, 3) matrix and the mask of frames where it is defined."""
    ok = np.isfinite(m).all(axis=(1, 2))
    safe = np.where(ok[:, None, None], m, np.eye(3))
    return Rotation.from_matrix(safe), ok


def solve(
    markers_mm: np.ndarray, frame_rate_hz: float, settings: SolveSettings = SolveSettings(), source: str = ""
) -> SkeletonMotion:
    """Solve the skeleton from markers in template role order, (n_frames, 41, 3) [mm], NaN = missing.

    Use :func:`resolve_roles` and :func:`role_array` to bring a file's markers into
    role order. Segments whose markers are missing are left unsolved (NaN) and
    listed in ``unsolved``; everything else is solved.
    """
    if markers_mm.ndim != 3 or markers_mm.shape[1:] != (len(PLUG_IN_GAIT_ROLES), 3):
        raise ValueError(
            f"markers must have shape (n_frames, {len(PLUG_IN_GAIT_ROLES)}, 3) in role order, got {markers_mm.shape}"
        )
    if not frame_rate_hz > 0:
        raise ValueError(f"frame rate must be positive, got {frame_rate_hz} Hz")
    n = markers_mm.shape[0]
    M = {r: markers_mm[:, k] for k, r in enumerate(PLUG_IN_GAIT_ROLES)}  # role -> (n, 3) [mm]
    r_mk = settings.marker_diameter_mm / 2
    seg: dict[str, np.ndarray] = {}  # segment -> (n, 3, 3)
    pos: dict[str, np.ndarray] = {}  # joint -> (n, 3) [mm]

    # Pelvis and hip centres (Harrington 2007, subject-median pelvis width and depth).
    lasi, rasi, lpsi, rpsi = (M[r] for r in PELVIS_ROLES)
    mid_asis, mid_psis = (lasi + rasi) / 2, (lpsi + rpsi) / 2
    seg["pelvis"] = _frame(lasi - rasi, mid_asis - mid_psis, "yx")
    with np.errstate(all="ignore"):
        pw = float(np.nanmedian(np.linalg.norm(lasi - rasi, axis=1))) if np.isfinite(lasi - rasi).any() else np.nan
        pd_ = (
            float(np.nanmedian(np.linalg.norm(mid_asis - mid_psis, axis=1)))
            if np.isfinite(mid_asis - mid_psis).any()
            else np.nan
        )
    hips_local = harrington_hip_mm(pw, pd_)
    for k, s in enumerate("LR"):
        pos[f"{s}Hip"] = mid_asis + np.einsum("nij,j->ni", seg["pelvis"], hips_local[k])
    pos["Hips"] = (pos["LHip"] + pos["RHip"]) / 2

    # Legs: chord-function knee and ankle centres; lateral is +y on the left, -y on the right.
    for s in "LR":
        sign = 1.0 if s == "L" else -1.0
        hjc = pos[f"{s}Hip"]
        kjc = chord(hjc, M[f"{s}THI"], M[f"{s}KNE"], settings.knee_width_mm / 2 + r_mk)
        ajc = chord(kjc, M[f"{s}SHN"], M[f"{s}ANK"], settings.ankle_width_mm / 2 + r_mk)
        pos[f"{s}Knee"], pos[f"{s}Ankle"], pos[f"{s}Toe"] = kjc, ajc, M[f"{s}TOE"]
        seg[f"{s}thigh"] = _frame(hjc - kjc, sign * (M[f"{s}KNE"] - kjc), "zy")
        seg[f"{s}shank"] = _frame(kjc - ajc, sign * (M[f"{s}ANK"] - ajc), "zy")
        seg[f"{s}foot"] = _frame(M[f"{s}TOE"] - M[f"{s}HEE"], sign * (M[f"{s}MT5"] - M[f"{s}TOE"]), "xy")

    # Thorax and head.
    top, bottom = (M["C7"] + M["CLAV"]) / 2, (M["T10"] + M["STRN"]) / 2
    seg["thorax"] = _frame(top - bottom, (M["CLAV"] + M["STRN"]) / 2 - (M["C7"] + M["T10"]) / 2, "zx")
    pos["Spine"], pos["Neck"] = bottom, top
    front, back = (M["LFHD"] + M["RFHD"]) / 2, (M["LBHD"] + M["RBHD"]) / 2
    left, right = (M["LFHD"] + M["LBHD"]) / 2, (M["RFHD"] + M["RBHD"]) / 2
    seg["head"] = _frame(front - back, left - right, "xy")
    pos["Head"] = (front + back) / 2

    # Arms.
    z_thorax = seg["thorax"][:, :, 2]
    for s in "LR":
        sign = 1.0 if s == "L" else -1.0
        sjc = M[f"{s}SHO"] - (settings.shoulder_offset_mm + r_mk) * z_thorax
        wjc = (M[f"{s}WRA"] + M[f"{s}WRB"]) / 2
        ejc = elbow_centre(sjc, M[f"{s}ELB"], wjc, settings.elbow_width_mm / 2 + r_mk, sign)
        radial = sign * (M[f"{s}WRA"] - M[f"{s}WRB"])
        pos[f"{s}Shoulder"], pos[f"{s}Elbow"], pos[f"{s}Wrist"], pos[f"{s}Hand"] = sjc, ejc, wjc, M[f"{s}FIN"]
        seg[f"{s}upperarm"] = _frame(sjc - ejc, sign * (M[f"{s}ELB"] - ejc), "zy")
        seg[f"{s}forearm"] = _frame(ejc - wjc, radial, "zy")
        seg[f"{s}hand"] = _frame(wjc - M[f"{s}FIN"], radial, "zy")

    rots: dict[str, Rotation] = {}
    ok: dict[str, np.ndarray] = {}
    for name, m in seg.items():
        rots[name], ok[name] = _to_rotation(m)
    J = len(JOINTS)
    local = np.full((n, J, 4), np.nan)
    centres = np.stack([pos[j.name] for j in JOINTS], axis=1)  # (n, J, 3)
    for k, j in enumerate(JOINTS):
        if j.segment is None:
            local[:, k] = (0.0, 0.0, 0.0, 1.0)
            continue
        if j.parent is None:
            q, good = rots[j.segment].as_quat(), ok[j.segment]
        else:
            pseg = _parent_segment(j)
            q = (rots[pseg].inv() * rots[j.segment]).as_quat()
            good = ok[pseg] & ok[j.segment]
        local[good, k] = q[good]

    # Rest offsets: the median of each joint centre in its parent's segment frame.
    offsets = np.zeros((J, 3))
    for k, j in enumerate(JOINTS):
        if j.parent is None:
            continue
        p = JOINT_NAMES.index(j.parent)
        pseg = _parent_segment(j)
        rel = np.einsum("nji,nj->ni", seg[pseg], centres[:, k] - centres[:, p])  # R^T (c_j - c_p)
        good = np.isfinite(rel).all(axis=1)
        offsets[k] = np.median(rel[good], axis=0) if good.any() else np.nan

    unsolved = []
    absent = {r for r in PLUG_IN_GAIT_ROLES if not np.isfinite(M[r]).any()}
    for k, j in enumerate(JOINTS):
        done = np.isfinite(centres[:, k]).all(axis=1) & np.isfinite(local[:, k]).all(axis=1)
        share = float(done.mean()) if n else 0.0
        if share == 1.0:
            continue
        what = f"{j.name} ({j.segment or 'end site'})"
        gone = [r for r in j.needs if r in absent]
        if gone:
            unsolved.append(f"{what}: not solved, markers {gone} are absent")
        else:
            unsolved.append(f"{what}: solved in {share:.1%} of frames (its markers have gaps left unfilled)")
    where = f"{source}: " if source else ""
    return SkeletonMotion(
        JOINT_NAMES,
        PARENTS,
        offsets,
        local,
        pos["Hips"].copy(),
        centres,
        float(frame_rate_hz),
        tuple(f"{where}{u}" for u in unsolved),
    )


def forward_kinematics(
    parents: tuple[int, ...], offsets_mm: np.ndarray, local_quat: np.ndarray, root_position_mm: np.ndarray
) -> np.ndarray:
    """(n_frames, n_joints, 3) joint positions [mm] from rest offsets, local rotations and the root.

    ``local_quat`` (n_frames, n_joints, 4) scalar-last; joint ``j`` sits at
    ``p_parent + R_parent(global) @ offsets_mm[j]`` and its global rotation is
    ``R_parent(global) * q_j``. NaN rotations propagate to the joints below them.
    """
    n, J = local_quat.shape[:2]
    out = np.full((n, J, 3), np.nan)
    glob: list[tuple[Rotation, np.ndarray]] = []
    for j in range(J):
        q = local_quat[:, j]
        good = np.isfinite(q).all(axis=1)
        r = Rotation.from_quat(np.where(good[:, None], q, (0.0, 0.0, 0.0, 1.0)))
        p = parents[j]
        if p < 0:
            out[:, j] = root_position_mm
            glob.append((r, good))
        else:
            rp, gp = glob[p]
            pos = out[:, p] + rp.apply(offsets_mm[j])
            pos[~gp] = np.nan
            out[:, j] = pos
            glob.append((rp * r, gp & good))
    return out


def fk_error_mm(motion: SkeletonMotion) -> np.ndarray:
    """Distances between forward-kinematics and solved joint centres over solved (frame, joint) pairs [mm]."""
    fk = forward_kinematics(motion.parents, motion.offsets_mm, motion.local_quat, motion.root_position_mm)
    d = np.linalg.norm(fk - motion.joint_centres_mm, axis=2)  # (n_frames, n_joints)
    d[:, 0] = np.nan  # the root is the input, not a reproduction
    return d[np.isfinite(d)]


def bone_lengths_mm(motion: SkeletonMotion) -> dict[str, float]:
    """Joint -> length of the bone from its parent [mm] (the rest offset's norm)."""
    return {
        name: float(np.linalg.norm(motion.offsets_mm[k]))
        for k, name in enumerate(motion.joints)
        if motion.parents[k] >= 0
    }


def bones(motion: SkeletonMotion) -> list[tuple[int, int]]:
    """(parent, child) joint index pairs, for drawing."""
    return [(p, j) for j, p in enumerate(motion.parents) if p >= 0]
